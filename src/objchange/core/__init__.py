"""The numeric core: boxes, the cell grid, summed-area tables, LOC maths, images and sizes."""
