"""Binary little-endian PLY files as thaw writes them (particle frames and surface meshes),
read with numpy. Blender's Python cannot be assumed to have the `thaw` module installed,
so the add-on reads the files itself, from the header's own description of the records."""

import numpy as np

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "<i2", "int16": "<i2", "ushort": "<u2", "uint16": "<u2",
    "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4",
    "float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8",
}


class PlyError(ValueError):
    pass


def read_ply(path):
    """Return (vertices, faces, comments): vertices a dict of numpy columns by property
    name, faces an (F, 3) int array of triangles or None."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise PlyError(f"{path}: not a PLY file")
    header = data[:end].decode("ascii", "replace").splitlines()
    body = memoryview(data)[end + len(b"end_header\n"):]
    if "format binary_little_endian 1.0" not in header:
        raise PlyError(f"{path}: only binary little-endian PLY is read")
    elements = []  # (name, count, [(prop, type)] or ("list", count_type, item_type, name))
    comments = []
    for line in header[1:]:
        words = line.split()
        if not words:
            continue
        if words[0] == "comment":
            comments.append(line[len("comment "):])
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            if words[1] == "list":
                elements[-1][2].append(("list", words[2], words[3], words[4]))
            else:
                elements[-1][2].append((words[2], words[1]))
    vertices, faces, offset = {}, None, 0
    for name, count, props in elements:
        if props and props[0][0] == "list":
            _, ctype, itype, _ = props[0]
            dtype = np.dtype([("n", _TYPES[ctype]), ("i", _TYPES[itype], (3,))])
            rec = np.frombuffer(body, dtype=dtype, count=count, offset=offset)
            if count and not np.all(rec["n"] == 3):
                raise PlyError(f"{path}: only triangle faces are read")
            offset += dtype.itemsize * count
            if name == "face":
                faces = rec["i"].astype(np.int32)
            continue
        dtype = np.dtype([(p, _TYPES[t]) for p, t in props])
        rec = np.frombuffer(body, dtype=dtype, count=count, offset=offset)
        offset += dtype.itemsize * count
        if name == "vertex":
            vertices = {p: rec[p] for p, _ in props}
    return vertices, faces, comments
