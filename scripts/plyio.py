"""The binary little-endian PLY clouds mapdiff writes, as numpy structured arrays (one field per
property), for the analysis scripts in this folder (they import it from beside themselves)."""

import sys

import numpy as np

TYPES = {'float': 'f4', 'double': 'f8', 'int': 'i4', 'uint': 'u4', 'uchar': 'u1', 'char': 'i1',
         'short': 'i2', 'ushort': 'u2'}


def read_ply(path):
    with open(path, 'rb') as f:
        header = b''
        while not header.endswith(b'end_header\n'):
            line = f.readline()
            if not line:
                sys.exit(f'{path}: no end_header')
            header += line
        lines = header.decode().splitlines()
        if not any(l.startswith('format binary_little_endian') for l in lines):
            sys.exit(f'{path}: not a binary little-endian PLY')
        props = [l.split()[1:] for l in lines if l.startswith('property')]
        n = int(next(l for l in lines if l.startswith('element vertex')).split()[2])
        dt = np.dtype([(p[1], '<' + TYPES[p[0]]) for p in props])
        return np.frombuffer(f.read(n * dt.itemsize), dt, n)
