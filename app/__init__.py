"""The viser app (installed as ``kinencode_app``): session state, scene, GUI and playback. Holds no maths."""
