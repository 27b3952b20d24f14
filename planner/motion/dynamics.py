"""Dynamics: how loud the music is sets how big the motion is.

The size of an entry's motion, a factor in [1 − dynamics, 1], follows the texture's energy at its onset
(every track's velocity × CC7 volume × CC11 expression, smoothed over about a bar, relative to the song's
loud level: `music.texture`): a crescendo grows, a quiet passage is small, a song at one level keeps full
size. Groove entries (the lead resting) are `groove` times that. The right hand's sweep, its accent
handles (L1, L2), the waist's and head's amplitude and the left hand's pulse scale by it.
"""

from __future__ import annotations

import numpy as np

from ..music import Melody
from ..music.texture import Texture
from ..style import Style
from .groove import is_groove


def size_at(texture: Texture, t_s: np.ndarray, style: Style) -> np.ndarray:
    """The motion's size (in [1 − dynamics, 1]) at times t (s) from the texture's energy."""
    return 1.0 - style.dynamics * (1.0 - np.clip(texture.energy_at(t_s), 0.0, 1.0))


def motion_size(melody: Melody, texture: Texture, style: Style) -> np.ndarray:
    """The size of each entry's motion: `size_at` its onset, times `groove` for groove entries."""
    size = size_at(texture, melody.onset_s, style)
    return np.where(is_groove(melody), style.groove * size, size)
