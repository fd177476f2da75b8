"""Figures and views: matplotlib building blocks, pyvista scenes (off screen), the JupyterLab
scan explorer."""
