"""mujoco.mjx imported without its mesh module (mjx_model.mjx_import): a model with a mesh still gets MJX's
mesh code, and a later `import trimesh` the real library. Each check runs in a fresh process, where the
import order is the one a run has."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

MESH_MODEL = """
import mujoco
xml = '''<mujoco><asset><mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/></asset>
<worldbody><geom type="plane" size="1 1 0.1"/>
<body pos="0 0 1"><freejoint/><geom type="mesh" mesh="tet"/></body></worldbody></mujoco>'''
m = mujoco.MjModel.from_xml_string(xml)
"""


def _run(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout.split()


def test_a_model_with_a_mesh_gets_mjx_mesh_code_through_the_stand_in():
    code = (
        "import sys, mjx_model.engine\n"
        "from mjx_model.mjx_import import mjx\n"
        "before = 'trimesh' in sys.modules\n" + MESH_MODEL + "mx = mjx.put_model(m)\n"
        "convex = mx._impl.mesh_convex[0]\n"
        "print(before, 'trimesh' in sys.modules, type(sys.modules['mujoco.mjx._src.mesh']).__name__,\n"
        "      len(convex.vert), len(convex.face))"
    )
    # The tetrahedron colliding with the plane: put_model builds its convex hull with MJX's own mesh code
    # (trimesh and scipy.spatial), 4 vertices and 4 faces.
    assert _run(code) == ["False", "True", "module", "4", "4"]


def test_a_later_import_of_the_mesh_libraries_is_the_real_one():
    code = (
        "import sys, mjx_model.engine, trimesh, scipy.spatial\n"
        "from mjx_model.mjx_import import Deferred\n"
        "print(isinstance(trimesh, Deferred), isinstance(scipy.spatial, Deferred),\n"
        "      hasattr(trimesh, 'Trimesh'), hasattr(scipy.spatial, 'ConvexHull'))"
    )
    assert _run(code) == ["False", "False", "True", "True"]


def test_mujoco_mjx_imported_first_is_left_as_it_is():
    # A user who imported mujoco.mjx before hopsweep has its mesh module loaded: nothing is stood in.
    code = (
        "import sys\nfrom mujoco import mjx\nimport mjx_model.engine\n"
        "print(type(sys.modules['mujoco.mjx._src.mesh']).__name__)"
    )
    assert _run(code)[-1:] == ["module"]  # after the notice mujoco.mjx prints when Warp is absent
