"""Open3D, imported without the lines it prints (in a notebook: "Jupyter environment detected ...", WebRTC)."""

from crossgrasp.quiet import quiet_native_output

with quiet_native_output():
    import open3d as o3d

__all__ = ["o3d"]
