"""MJCF files, shipped as package data ``pdip_mj.models``; see `pdip_mj.model.model_path`."""
