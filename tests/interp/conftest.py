import sys
from pathlib import Path

# tests/interp/interp_helpers.py is imported by path (pytest runs with --import-mode=importlib)
sys.path.insert(0, str(Path(__file__).parent))
