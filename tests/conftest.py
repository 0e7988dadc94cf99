import sys
from pathlib import Path

# test helpers that live beside the tests (e.g. tests/machine/appendix_a.py)
sys.path.insert(0, str(Path(__file__).parent / "machine"))
