"""A board's printed face for the renderer: Drake's render engines texture a mesh through its OBJ
material (``map_Kd``), so a face is an OBJ quad on z = 0 facing -z, its material and its PNG
texture, written once in a folder named by a hash of what they show and shared by every
process that builds the same face.
"""

import hashlib
import json
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

# A light board (100 g): carried by an arm (eye-to-hand), not SDF's default 1 kg and 1 kg m^2.
BOARD_INERTIAL = """
      <inertial><mass>0.1</mass>
        <inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz></inertia></inertial>"""
FACE_FORMAT = 2  # the files' layout, in the folder's hash: a new layout is a new folder
# A board's body starts this far behind its face (z = 0), so the face wins the depth test.
BOARD_RECESS = 1e-4


def printed_board_sdf(model_name: str, folder: Path, lo, hi, thickness: float,
                      rgba=(1.0, 1.0, 1.0, 1.0)) -> str:
    """An SDF model string with one body ``board``, visuals only: the printed face of
    ``folder`` (`face_folder`) on z = 0 over [lo, hi], and the board's body (``thickness``,
    colour ``rgba``) just behind it."""
    (x0, y0), (x1, y1) = lo, hi
    colour = " ".join(f"{c:g}" for c in rgba)
    return f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{model_name}">
    <link name="board">{BOARD_INERTIAL}
      <visual name="face">
        <geometry><mesh><uri>{(folder / "face.obj").as_uri()}</uri></mesh></geometry>
      </visual>
      <visual name="board">
        <pose>{0.5 * (x0 + x1):.12g} {0.5 * (y0 + y1):.12g} \
{BOARD_RECESS + 0.5 * thickness:.12g} 0 0 0</pose>
        <geometry><box><size>{x1 - x0:.12g} {y1 - y0:.12g} {thickness:g}</size>
        </box></geometry>
        <material><diffuse>{colour}</diffuse></material>
      </visual>
    </link>
  </model>
</sdf>
"""


def face_folder(kind: str, key: dict, texture_rgb: np.ndarray, lo, hi, alpha: float = 1.0
                ) -> Path:
    """The folder of ``face.obj``, ``face.mtl`` and ``face.png`` for the texture
    ``texture_rgb`` (rows, cols, 3) uint8 printed over the rectangle [lo, hi] (x, y in m) of
    z = 0, its row 0 at y = lo[1] and column 0 at x = lo[0]; under the system's temporary
    folder, in ``ibvs_<kind>`` and named by a hash of ``key`` (what the texture shows and the
    code that drew it)."""
    digest = hashlib.sha256(json.dumps([FACE_FORMAT, key], sort_keys=True).encode()
                            ).hexdigest()[:16]
    folder = Path(tempfile.gettempdir()) / f"ibvs_{kind}" / digest
    if (folder / "face.obj").exists():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    # RGBA: RenderEngineGl reads a texture's rows as 4-byte aligned, so an RGB one whose width
    # is not a multiple of 4 comes out sheared.
    cv2.imwrite(str(staging / "face.png"), cv2.cvtColor(texture_rgb, cv2.COLOR_RGB2BGRA))
    (staging / "face.mtl").write_text(f"newmtl face\nKd 1 1 1\nd {alpha:g}\nmap_Kd face.png\n")
    (x0, y0), (x1, y1) = lo, hi
    # The texture's row 0 (its top) is v = 1 in OBJ's texture coordinates.
    (staging / "face.obj").write_text(f"""mtllib face.mtl
v {x0:.12g} {y0:.12g} 0
v {x1:.12g} {y0:.12g} 0
v {x1:.12g} {y1:.12g} 0
v {x0:.12g} {y1:.12g} 0
vt 0 1
vt 1 1
vt 1 0
vt 0 0
vn 0 0 -1
usemtl face
f 1/1/1 4/4/1 3/3/1
f 1/1/1 3/3/1 2/2/1
""")
    try:
        os.rename(staging, folder)
    except OSError:  # another process wrote the same face first
        for path in staging.iterdir():
            path.unlink()
        staging.rmdir()
    return folder
