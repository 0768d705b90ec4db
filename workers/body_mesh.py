"""The icosahedron body as a convex mesh: 20 faces at the inradius, vertices cut off.

The authors used CAD meshes; we generate a mesh with the spec's extents so the URDF needs
no external assets. The mesh is the intersection of the 20 face half-spaces with 12
vertex-cut half-spaces.
"""

from __future__ import annotations

import functools

import numpy as np
import trimesh
from morphid.schemas.constants import BODY_INRADIUS_M, BODY_VERTEX_CUT_RADIUS_M, NUM_FACES
from morphid.workers.kinematics import face_normal
from scipy.spatial import HalfspaceIntersection

BODY_MESH_NAME = "morphid-body.obj"


def _vertices_of(normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    halfspaces = np.hstack([normals, -offsets[:, None]])  # n.x - offset <= 0
    return HalfspaceIntersection(halfspaces, np.zeros(3)).intersections


@functools.lru_cache(maxsize=1)
def body_mesh() -> trimesh.Trimesh:
    normals = np.array([face_normal(f) for f in range(NUM_FACES)])
    face_offsets = np.full(NUM_FACES, BODY_INRADIUS_M)
    corners = _vertices_of(normals, face_offsets)
    corners = np.unique(np.round(corners, 9), axis=0)
    cut_normals = corners / np.linalg.norm(corners, axis=1, keepdims=True)
    vertices = _vertices_of(
        np.vstack([normals, cut_normals]),
        np.concatenate([face_offsets, np.full(len(cut_normals), BODY_VERTEX_CUT_RADIUS_M)]),
    )
    return trimesh.Trimesh(vertices=vertices).convex_hull


@functools.lru_cache(maxsize=1)
def body_radius() -> float:
    """Distance from the centre to the farthest point of the body, m."""
    return float(np.linalg.norm(body_mesh().vertices, axis=1).max())


@functools.lru_cache(maxsize=1)
def body_mesh_obj() -> str:
    """The mesh as Wavefront OBJ text (deterministic, so its file can be content-addressed)."""
    return trimesh.exchange.obj.export_obj(body_mesh(), include_normals=False, include_texture=False)
