"""The math layer imports numpy and scipy only: checked by importing it with the rest blocked."""

import subprocess
import sys

BLOCKER = r"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {"open3d", "trimesh", "click", "rich", "polars", "pyarrow", "threadpoolctl"}:
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
import numpy as np
import pointalign.core as core
T = core.fit(np.eye(3), np.eye(3) + 1.0)
r = __import__("pointalign.core.robust.ransac", fromlist=["ransac"])
print("ok", bool(np.allclose(T.translation, 1.0)))
"""


def test_core_imports_only_numpy_and_scipy():
    done = subprocess.run([sys.executable, "-c", BLOCKER], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok True"


def test_help_does_not_import_heavy_libraries():
    code = (
        "import sys; from pointalign.cli.main import main\ntry:\n main(['--help'])\nexcept SystemExit: pass\n"
        "print(sorted(m for m in ('numpy', 'open3d', 'polars', 'scipy', 'trimesh') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip().endswith("[]"), done.stdout


def test_correspondence_path_never_imports_open3d(tmp_path):
    pairs = tmp_path / "p.csv"
    pairs.write_text("sx,sy,sz,tx,ty,tz\n0,0,0,1,0,0\n1,0,0,2,0,0\n0,1,0,1,1,0\n0,0,1,1,0,1\n")
    code = (
        "import sys; from pointalign.cli.main import main\n"
        f"try:\n main(['align', {str(pairs)!r}, '-q'])\nexcept SystemExit: pass\n"
        "print('open3d' in sys.modules, 'trimesh' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip().splitlines()[-1] == "False False", done.stdout + done.stderr
