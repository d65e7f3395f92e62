"""The objects to grasp: model, library, catalogue, procedural and YCB sets, meshes, decomposition, rest poses."""
