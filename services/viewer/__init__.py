"""The viewer: what PICO sees and thinks, drawn with OpenCV and served over HTTP."""
