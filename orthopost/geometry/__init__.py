"""orthopost.geometry: meshes beside the data flow (workspace, fixtures, collisions, machine model).

A side branch of the pipeline (docs/workspace.md): it reads the machine and,
for collisions, the kinematics stage's output; nothing in the main chain
imports it.  The modules, one concept each:

============================  ==============================================================
``geometry.sdf``              :class:`DistanceGrid`, signed distance sampled on a regular grid
``geometry.workspace``        workspace fields on a grid, envelope meshes (marching cubes),
                              the program's margin to the conditioned boundary
``geometry.fixture``          fixture / stock meshes: reading, units, placement
``geometry.interference``     bars as capsules, carriages as boxes, the tool, against a mesh
``geometry.machine_model``    the machine's own geometry as a GLB (Foxglove ModelPrimitive)
``geometry.plot``             psi / kappa slice pictures (matplotlib)
============================  ==============================================================

trimesh, scikit-image, scipy and matplotlib are imported inside the functions
that need them, never when this package is imported.
"""
