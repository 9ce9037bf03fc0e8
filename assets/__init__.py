"""The embedded default: the study model of the recordings, the study sampled from it and the bundle trained on it
(see PROVENANCE.md)."""

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent
DEFAULT_STUDY = ASSETS_DIR / "study.csv.gz"
DEFAULT_MODEL = ASSETS_DIR / "recordings_model.npz"
DEFAULT_BUNDLE = ASSETS_DIR / "bundle"
