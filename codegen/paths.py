"""Where things live in a checkout."""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEMPLATES = ROOT / "codegen" / "templates"
GENERATED = ROOT / "generated"
BUILD = ROOT / "build"
