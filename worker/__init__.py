"""rq jobs of ShapeSpectra: read a mesh from Redis, run the library, store the bands back."""
