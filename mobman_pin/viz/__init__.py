"""The visualization layer: self-contained HTML animations (meshcat, no server) and PNG figures."""

from . import figures, html
from .figures import (
    FIGURE_FILES,
    plot_ee_errors,
    plot_overview,
    plot_paths,
    plot_platform_errors,
    plot_result,
    plot_study,
    plot_torque_comparison,
    plot_torques,
)
from .html import animate_result, export_html

__all__ = [*figures.__all__, *html.__all__]
