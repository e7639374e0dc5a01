"""Data: the synthetic renderer and its cache, dataset loaders (DrivingStereo, SceneFlow, a folder), the factory."""
