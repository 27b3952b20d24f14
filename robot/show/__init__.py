"""The show, as a library: what a show is asked to be (`ShowRequest`), each rig's part of it (plan,
trajectory, verdict, options), running it on its bus and the report it ends with, the desk's state
machine, and the session every show shares (the bus or the simulator, the stop signals, the report).
The command line (robot/cli) parses options into a request and prints; the benches and tests call this.
"""
