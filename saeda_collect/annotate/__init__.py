"""Label windows in Rerun: the annotation both faces of the label pad drive, and its link to the viewer."""
