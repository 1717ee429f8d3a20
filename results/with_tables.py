"""Copy every scenario of a folder with extra TOML tables appended, under the same names, so
that a batch over the copies meets, seed by seed, the same situations as the committed rows
of the originals (``results/policy_in_traffic.py`` then compares the two side by side).

    python results/with_tables.py scenarios/ OUT_DIR 'TABLES'

``TABLES`` is TOML text, e.g. ``'[controller.shield]\\nfar_lane_check = true'``. A scenario that
already has a table of the same name is refused (the copy would have it twice)."""

import sys
import tomllib
from pathlib import Path

if len(sys.argv) != 4:
    sys.exit(__doc__)
src, out, extra = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3].replace("\\n", "\n")
tables = [line.strip() for line in extra.splitlines() if line.strip().startswith("[")]
tomllib.loads(extra)  # a clear error for malformed tables, before anything is written
files = sorted(src.glob("*.toml"))
if not files:
    sys.exit(f"{src}: no scenario files")
out.mkdir(parents=True, exist_ok=True)
for path in files:
    text = path.read_text()
    clash = [t for t in tables if t in text]
    if clash:
        sys.exit(f"{path}: already has {', '.join(clash)}")
    (out / path.name).write_text(text.rstrip("\n") + "\n\n" + extra.strip() + "\n")
print(f"{len(files)} scenarios -> {out}")
