"""Where the project's data files live."""

from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parent.parent
ASSETS_DIR = PROJECT_ROOT / "assets"
GO2_MJCF = ASSETS_DIR / "go2" / "go2.xml"
