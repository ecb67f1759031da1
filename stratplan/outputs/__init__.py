"""What a plan leaves behind: controls.csv, trajectory.csv, summary.json, and the plots of the
paper's Figures 3-7 (path, states) with the gait, convergence and animation; written atomically."""
from .files import (PLOTS, atomic_write, check_output_folder, controls_csv, default_out_dir, plot_names, summary,
                    trajectory_csv, write_outputs)

__all__ = ["write_outputs", "PLOTS", "plot_names", "check_output_folder", "controls_csv", "trajectory_csv", "summary", "atomic_write", "default_out_dir"]
