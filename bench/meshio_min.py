"""Minimal mesh and landmark I/O for the benchmark (standard library and numpy only).

Reads the legacy VTK POLYDATA files lapshape writes (BINARY big-endian or ASCII; POINTS,
POLYGONS, point data as one FIELD block) and writes ASCII OFF, which lapshape reads in the same
vertex order.
"""

import numpy as np

_VTK_TYPES = {
    "float": ">f4",
    "double": ">f8",
    "int": ">i4",
    "vtkidtype": ">i4",
    "long": ">i8",
    "unsigned_char": ">u1",
    "char": ">i1",
    "short": ">i2",
    "unsigned_short": ">u2",
    "unsigned_int": ">u4",
}


class _Reader:
    def __init__(self, data):
        self.b = data
        self.i = 0

    def line(self):
        """The next non-blank line, as text."""
        while True:
            if self.i >= len(self.b):
                return None
            j = self.b.find(b"\n", self.i)
            if j < 0:
                j = len(self.b)
            s = self.b[self.i : j].decode("latin-1").strip()
            self.i = j + 1
            if s:
                return s

    def binary(self, count, dtype):
        dt = np.dtype(_VTK_TYPES[dtype])
        n = count * dt.itemsize
        a = np.frombuffer(self.b, dtype=dt, count=count, offset=self.i)
        self.i += n
        return a.astype(np.float64 if dt.kind == "f" else np.int64)

    def ascii(self, count, dtype):
        vals = []
        while len(vals) < count:
            s = self.line()
            if s is None:
                raise ValueError("unexpected end of file")
            vals.extend(s.split())
        kind = np.float64 if dtype in ("float", "double") else np.int64
        return np.array(vals[:count], dtype=kind)


def read_vtk(path):
    """(vertices (n, 3), faces (m, 3), point_data {name: array}) of a legacy VTK POLYDATA file."""
    with open(path, "rb") as f:
        r = _Reader(f.read())
    r.line()  # version
    r.line()  # title
    fmt = r.line().upper()
    if fmt not in ("ASCII", "BINARY"):
        raise ValueError(f"{path}: not a legacy VTK file (format line {fmt!r})")
    read = r.binary if fmt == "BINARY" else r.ascii
    verts = faces = None
    point_data = {}
    while True:
        s = r.line()
        if s is None:
            break
        w = s.split()
        key = w[0].upper()
        if key == "DATASET":
            if w[1].upper() != "POLYDATA":
                raise ValueError(f"{path}: DATASET {w[1]} is not POLYDATA")
        elif key == "POINTS":
            n = int(w[1])
            verts = read(3 * n, w[2].lower()).reshape(n, 3)
        elif key == "POLYGONS":
            nf, size = int(w[1]), int(w[2])
            flat = read(size, "int")
            if size != 4 * nf or np.any(flat[0::4] != 3):
                raise ValueError(f"{path}: only triangle POLYGONS are read here")
            faces = flat.reshape(nf, 4)[:, 1:]
        elif key == "POINT_DATA":
            pass
        elif key == "FIELD":
            for _ in range(int(w[2])):
                name, ncomp, ntup, dtype = r.line().split()
                a = read(int(ncomp) * int(ntup), dtype.lower())
                point_data[name] = a.reshape(int(ntup), int(ncomp)).squeeze()
        else:
            raise ValueError(f"{path}: unexpected section {key}")
    if verts is None or faces is None:
        raise ValueError(f"{path}: no POINTS or POLYGONS")
    return verts, faces.astype(np.int64), point_data


def write_off(path, verts, faces):
    """ASCII OFF with round-trip float precision (17 significant digits)."""
    with open(path, "w") as f:
        f.write("OFF\n")
        f.write(f"{len(verts)} {len(faces)} 0\n")
        for v in verts:
            f.write(f"{v[0]:.17g} {v[1]:.17g} {v[2]:.17g}\n")
        for t in faces:
            f.write(f"3 {t[0]} {t[1]} {t[2]}\n")


def read_landmarks(path):
    """A landmark CSV (`name,x,y,z`, `name,index,x,y,z` or the surface-point form
    `name,index,x,y,z,face,w0,w1,w2`, optional header) as a list of
    (name, index or None, (x, y, z), site) with site (face, (w0, w1, w2)) for a surface point
    and None otherwise."""
    out = []
    with open(path) as f:
        for row in f:
            row = row.strip()
            if not row or row.startswith("#"):
                continue
            c = [x.strip() for x in row.split(",")]
            try:
                xyz = tuple(float(x) for x in c[-3:]) if len(c) != 9 else tuple(float(x) for x in c[2:5])
            except ValueError:
                continue  # header line
            idx = int(c[1]) if len(c) in (5, 9) else None
            site = None
            if len(c) == 9 and c[5]:
                site = (int(c[5]), tuple(float(w) for w in c[6:9]))
            out.append((c[0], idx, xyz, site))
    return out


def landmark_position(verts, faces, idx, site):
    """A landmark's position on a mesh of the template's connectivity: its surface point's
    barycentric weights on its face, or its vertex."""
    if site is None:
        return verts[idx]
    face, w = site
    return sum(wk * verts[v] for wk, v in zip(w, faces[face]))
