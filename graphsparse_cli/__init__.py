"""graphsparse: learned sparsification of RRT exploration graphs (Sastry, Poudel, Li)."""

__version__ = "0.2.0"
