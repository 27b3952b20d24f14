"""What a show looks and sounds like away from the robot: plots of a plan (`plots`: PNG, preview GIF),
the rig rendered (`render`: MuJoCo frames → MP4) and the song as sound (`audio`: FluidSynth → WAV)."""
