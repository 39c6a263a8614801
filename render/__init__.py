"""The render stage (OpenCV): scene previews now; BEV layouts, front views, captions and the dataset writer next."""
