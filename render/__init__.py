"""The render stage (OpenCV; runs the simulator): BEV layouts, front views, captions, the dataset writer (synth)."""
