"""#25 --subdivide: Catmull–Clark on the polygon cage against a plain reference implementation written
here (level 5 + limit masks), boundary / crease / corner rules by their defining properties, and the
flag on every command that reads a stage."""

from __future__ import annotations

from collections import defaultdict

import linestyle as ls
import numpy as np
import pytest
from _usdref import add_camera, cube_polys, define_mesh, new_stage, torus_polys
from click.testing import CliRunner

# -- reference: textbook Catmull–Clark for closed meshes, loops and dicts ----------------------------


def _ref_step(verts, faces):
    verts = [np.asarray(v, float) for v in verts]
    face_pts = [np.mean([verts[i] for i in f], axis=0) for f in faces]
    edge_faces = defaultdict(list)
    for fi, f in enumerate(faces):
        for i in range(len(f)):
            edge_faces[tuple(sorted((f[i], f[(i + 1) % len(f)])))].append(fi)
    edge_pt = {}
    for e, fs in edge_faces.items():
        assert len(fs) == 2, "reference handles closed manifold cages only"
        edge_pt[e] = (verts[e[0]] + verts[e[1]] + face_pts[fs[0]] + face_pts[fs[1]]) / 4
    v_faces, v_edges = defaultdict(list), defaultdict(list)
    for fi, f in enumerate(faces):
        for i in f:
            v_faces[i].append(fi)
    for e in edge_faces:
        v_edges[e[0]].append(e)
        v_edges[e[1]].append(e)
    new_v = []
    for i, p in enumerate(verts):
        n = len(v_faces[i])
        F = np.mean([face_pts[f] for f in v_faces[i]], axis=0)
        R = np.mean([(verts[a] + verts[b]) / 2 for a, b in v_edges[i]], axis=0)
        new_v.append((F + 2 * R + (n - 3) * p) / n)
    index = {}
    for e, p in edge_pt.items():
        index[e] = len(new_v)
        new_v.append(p)
    fstart = len(new_v)
    new_v += face_pts
    new_f = []
    for fi, f in enumerate(faces):
        k = len(f)
        for i in range(k):
            a, b, c = f[(i - 1) % k], f[i], f[(i + 1) % k]
            new_f.append(
                (b, index[tuple(sorted((b, c)))], fstart + fi, index[tuple(sorted((a, b)))])
            )
    return new_v, new_f


def _ref_limit(verts, quads):
    nb, diag = defaultdict(set), defaultdict(list)
    for q in quads:
        for i in range(4):
            nb[q[i]].update((q[(i + 1) % 4], q[(i - 1) % 4]))
            diag[q[i]].append(q[(i + 2) % 4])
    out = []
    for i, v in enumerate(verts):
        n = len(nb[i])
        e = sum(verts[j] for j in nb[i])
        d = sum(verts[j] for j in diag[i])
        out.append((n * n * v + 4 * e + d) / (n * (n + 5)))
    return np.array(out)


def reference_limit(points, counts, indices, levels=5):
    faces, k = [], 0
    for c in counts:
        faces.append(tuple(indices[k : k + c]))
        k += c
    verts = list(points)
    for _ in range(levels):
        verts, faces = _ref_step(verts, faces)
    return _ref_limit(verts, faces), np.array(faces)


def _closest_on_triangles(p, a, b, c):
    """Closest points on triangles (a, b, c) to points p, row by row (Ericson 2005, 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        out = a + ab * (vb * denom)[:, None] + ac * (vc * denom)[:, None]
        w_ab = d1 / (d1 - d3)
        w_ac = d2 / (d2 - d6)
        w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    cases = [
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * w_ab[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * w_ac[:, None]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + (c - b) * w_bc[:, None]),
    ]
    done = np.zeros(len(p), bool)
    for cond, value in cases:
        take = cond & ~done
        out[take] = value[take]
        done |= take
    return out


def _surface_distance(points, ref_vertices, ref_quads, k=24):
    """Distance from each point to the reference quad mesh (its triangles; exact for the k
    triangles with the nearest centroids, which hold the nearest one on these smooth meshes)."""
    from scipy.spatial import cKDTree

    tris = np.concatenate([ref_quads[:, [0, 1, 2]], ref_quads[:, [0, 2, 3]]])
    corners = ref_vertices[tris]
    _, near = cKDTree(corners.mean(axis=1)).query(points, k=min(k, len(tris)))
    near = near.reshape(len(points), -1)
    best = np.full(len(points), np.inf)
    for j in range(near.shape[1]):
        t = corners[near[:, j]]
        q = _closest_on_triangles(points, t[:, 0], t[:, 1], t[:, 2])
        best = np.minimum(best, np.linalg.norm(points - q, axis=1))
    return best


def write_cage(path, polys, tags=None):
    stage = new_stage(path)
    mesh = define_mesh(stage, "/World/Cage", *polys, scheme="catmullClark")
    if tags:
        tags(mesh)
    add_camera(stage, "/World/Camera", (0.3, 0.4, 7.0))
    stage.GetRootLayer().Save()
    return path


CAGES = {
    "cube": lambda: cube_polys(2.0),
    "torus": lambda: torus_polys(1.0, 0.45, 12, 8),
}


@pytest.mark.parametrize("name", sorted(CAGES))
def test_subdivide_2_is_within_1_percent_of_the_catmull_clark_limit(tmp_path, name):
    polys = CAGES[name]()
    path = write_cage(tmp_path / f"{name}.usda", polys)
    points, counts, indices = polys
    ref_v, ref_q = reference_limit(points, counts, indices, levels=5 if name == "cube" else 4)
    radius = 0.5 * np.linalg.norm(points.max(0) - points.min(0))
    frame = ls.open_stage(path, subdivide=2).frame(0)
    assert frame.face_count == 2 * 16 * len(counts)
    ours = frame.vertices
    # every refined vertex on the limit surface, and the limit surface covered by the refined mesh
    assert _surface_distance(ours, ref_v, ref_q).max() <= 0.01 * radius
    # between its vertices the level-2 mesh is facets (1.7 % of the radius for the six-quad cube);
    # level 3 covers the limit surface within 1 %
    fine = ls.open_stage(path, subdivide=3).frame(0)
    back = _surface_distance(ref_v, fine.vertices, _quads_of(fine)).max()
    assert back <= 0.01 * radius
    cage = ls.open_stage(path, subdivide=0).frame(0)
    assert _surface_distance(cage.vertices, ref_v, ref_q).max() > 0.05 * radius  # the cage is off


def _quads_of(frame):
    # the frame keeps each quad's two triangles together: (a, b, c), (a, c, d)
    t = frame.faces.reshape(-1, 2, 3)
    return np.stack([t[:, 0, 0], t[:, 0, 1], t[:, 0, 2], t[:, 1, 2]], 1)


def test_auto_refines_a_coarse_cage_to_the_limit_and_leaves_none_meshes(tmp_path):
    polys = CAGES["cube"]()
    path = write_cage(tmp_path / "cube.usda", polys)
    seq = ls.open_stage(path)  # default: auto
    ref_v, ref_q = reference_limit(*polys, levels=5)
    radius = 0.5 * np.linalg.norm(polys[0].max(0) - polys[0].min(0))
    frame = seq.frame(0)
    assert frame.face_count > 12 * 16  # at least two levels for a six-quad cage
    assert _surface_distance(frame.vertices, ref_v, ref_q).max() <= 0.01 * radius
    stage = new_stage(tmp_path / "flat.usda")
    define_mesh(stage, "/World/Box", *polys, scheme="none")
    stage.GetRootLayer().Save()
    assert ls.open_stage(tmp_path / "flat.usda").frame(0).face_count == 12


def _grid(n=4, half=2.0):
    xs = np.linspace(-half, half, n + 1)
    pts = np.array([(x, y, 0.0) for y in xs for x in xs])
    idx = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            idx += [a, a + 1, a + n + 2, a + n + 1]
    return pts, [4] * (n * n), idx


def _open_frame(tmp_path, name, pts, counts, idx, tags=None, boundary=None, levels=3):
    stage = new_stage(tmp_path / f"{name}.usda")
    mesh = define_mesh(stage, "/World/Sheet", pts, counts, idx, scheme="catmullClark")
    if boundary:
        mesh.CreateInterpolateBoundaryAttr(boundary)
    if tags:
        tags(mesh)
    add_camera(stage, "/World/Camera", (0.0, 0.0, 8.0))
    stage.GetRootLayer().Save()
    return ls.open_stage(tmp_path / f"{name}.usda", subdivide=levels).frame(0)


def test_boundary_rules(tmp_path):
    pts, counts, idx = _grid()
    pts[:, 2] = np.where((np.abs(pts[:, 0]) < 1.9) & (np.abs(pts[:, 1]) < 1.9), 0.8, 0.0)
    frame = _open_frame(tmp_path, "sheet", pts, counts, idx)
    v = frame.vertices
    rim = (np.abs(np.abs(v[:, 0]) - 2) < 1e-9) | (np.abs(np.abs(v[:, 1]) - 2) < 1e-9)
    # the straight planar boundary stays straight and planar (boundary edges are sharp) ...
    outer = np.maximum(np.abs(v[:, 0]), np.abs(v[:, 1]))
    assert outer.max() <= 2 + 1e-9 and np.abs(v[rim, 2]).max() < 1e-9
    assert rim.sum() >= 4 * 4 * 8  # the whole refined rim lies on the square
    # ... and edgeAndCorner pins the four grid corners
    for corner in [(-2, -2), (2, -2), (2, 2), (-2, 2)]:
        assert np.min(np.linalg.norm(v[:, :2] - corner, axis=1)) < 1e-9
    # edgeOnly rounds the corners off
    frame = _open_frame(tmp_path, "edge_only", pts, counts, idx, boundary="edgeOnly")
    d = np.linalg.norm(frame.vertices[:, :2] - [2, 2], axis=1).min()
    assert d > 0.05


def _ridge_sheet():
    pts, counts, idx = _grid(6, 3.0)
    on_line = np.abs(pts[:, 1]) < 1e-9
    pts[on_line, 2] = 1.0
    chain = [int(i) for i in np.flatnonzero(on_line)]
    return pts, counts, idx, chain


@pytest.mark.parametrize("sharpness, expected", [(10.0, "sharp"), (1.0, "semi"), (0.0, "smooth")])
def test_creases(tmp_path, sharpness, expected):
    from pxr import Vt

    pts, counts, idx, chain = _ridge_sheet()

    def tags(mesh):
        if sharpness:
            mesh.CreateCreaseIndicesAttr(Vt.IntArray(chain))
            mesh.CreateCreaseLengthsAttr(Vt.IntArray([len(chain)]))
            mesh.CreateCreaseSharpnessesAttr(Vt.FloatArray([sharpness]))

    v = _open_frame(tmp_path, f"crease{sharpness}", pts, counts, idx, tags).vertices
    middle = (np.abs(v[:, 1]) < 1e-9) & (np.abs(v[:, 0]) < 2.0)
    height = v[middle, 2].max()
    if expected == "sharp":  # an infinitely sharp straight crease keeps its ridge exactly
        assert np.allclose(v[middle, 2], 1.0, atol=1e-9)
    elif expected == "semi":
        assert 0.6 < height < 0.999
    else:
        assert height < 0.75
    # the crease leaves the far flat parts flat
    assert np.abs(v[np.abs(v[:, 1]) > 2.2, 2]).max() < 0.05


def test_corner_tag_pins_a_peak(tmp_path):
    from pxr import Vt

    pts, counts, idx = _grid(4, 2.0)
    centre = int(np.argmin(np.linalg.norm(pts[:, :2], axis=1)))
    pts[centre, 2] = 1.0

    def tags(mesh):
        mesh.CreateCornerIndicesAttr(Vt.IntArray([centre]))
        mesh.CreateCornerSharpnessesAttr(Vt.FloatArray([10.0]))

    pinned = _open_frame(tmp_path, "corner", pts, counts, idx, tags).vertices
    smooth = _open_frame(tmp_path, "nocorner", pts, counts, idx).vertices
    assert pinned[:, 2].max() == pytest.approx(1.0, abs=1e-9)
    assert smooth[:, 2].max() < 0.6


COMMANDS = ["maps", "npr", "render", "embed", "studio", "info", "keyframes add", "restyle"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_stage_command_takes_subdivide(command):
    from linestyle.cli import main

    result = CliRunner().invoke(main, command.split() + ["--help"])
    assert result.exit_code == 0 and "--subdivide" in result.output, result.output


def test_cli_subdivide_draws_the_smooth_surface(tmp_path):
    from linestyle.cli import main

    path = write_cage(tmp_path / "cube.usda", CAGES["cube"]())
    sizes = {}
    for level in ("0", "2"):
        out = tmp_path / f"m{level}"
        result = CliRunner().invoke(
            main, ["maps", str(path), "-o", str(out), "--subdivide", level, "--size", "128"]
        )
        assert result.exit_code == 0, result.output
        (npz,) = sorted(out.glob("*.npz"))
        sizes[level] = np.load(npz)["mask"].sum()
    assert sizes["2"] < 0.8 * sizes["0"]  # the limit of a cube cage is a much smaller rounded blob
    bad = CliRunner().invoke(
        main, ["maps", str(path), "-o", str(tmp_path / "x"), "--subdivide", "9"]
    )
    assert bad.exit_code == 2 and "subdivide" in bad.output
