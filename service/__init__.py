"""The ShapeSpectra HTTP service: FastAPI in front, rq workers behind, Redis between."""
