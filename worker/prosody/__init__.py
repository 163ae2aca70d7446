"""Visual-prosody conditions (thesis 4.3): NO_PROSODY, RANDOM, SPEECH_DRIVEN, GROUND_TRUTH."""

from worker.prosody.conditions import (
    CONDITIONS,
    EYEBROW_FAPS,
    GROUND_TRUTH,
    HEAD_FAPS,
    NO_PROSODY,
    PROSODY_FAPS,
    RANDOM,
    SPEECH_DRIVEN,
)
from worker.prosody.speech import SpeechDrivenOptions, speech_driven_prosody

__all__ = [
    "CONDITIONS",
    "EYEBROW_FAPS",
    "GROUND_TRUTH",
    "HEAD_FAPS",
    "NO_PROSODY",
    "PROSODY_FAPS",
    "RANDOM",
    "SPEECH_DRIVEN",
    "SpeechDrivenOptions",
    "speech_driven_prosody",
]
