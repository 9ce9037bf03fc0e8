"""The embedded default: the synthetic study and the bundle trained on it (see PROVENANCE.md)."""

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent
DEFAULT_STUDY = ASSETS_DIR / "study.csv.gz"
DEFAULT_BUNDLE = ASSETS_DIR / "bundle"
