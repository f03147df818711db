"""Package the add-on as an installable zip: python3 integrations/blender/make_zip.py [OUT]
(default: integrations/blender/thaw_blender.zip). Install it in Blender with
Edit > Preferences > Add-ons > Install..., then enable "thaw run importer"."""

import sys
import zipfile
from pathlib import Path

here = Path(__file__).resolve().parent
out = Path(sys.argv[1]) if len(sys.argv) > 1 else here / "thaw_blender.zip"
with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
    for f in sorted((here / "thaw_blender").glob("*.py")):
        z.write(f, f"thaw_blender/{f.name}")
print(out)
