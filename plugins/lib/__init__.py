"""The numerical library: Laplacians, orderings, the Reeb graph, extrema, contours, voxels,
geodesics, graph filtering, axes. No stage lives here: these modules register nothing and
import no stage and no toolkit module, so any stage may build on them.
"""
