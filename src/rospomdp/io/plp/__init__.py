"""rospomdp.io.plp: the PLP front-end (ROS-POMDP dialect) -> the one model.

``read_plp_folder(path)`` reads a folder with one Environment file and PLP files into a
``Model``; ``read_plp_file(path)`` reads any single PLP file (also the 2016 examples) as a typed
document; ``read_documents(path)`` reads every XML file of a folder as documents.
"""

from rospomdp.io.plp.doc import read_document, read_plp_file
from rospomdp.io.plp.lower import (
    DEFAULT_INVALID_PENALTY,
    PLPFolder,
    read_documents,
    read_plp_folder,
    read_plp_folder_full,
)

__all__ = [
    "DEFAULT_INVALID_PENALTY",
    "PLPFolder",
    "read_document",
    "read_documents",
    "read_plp_file",
    "read_plp_folder",
    "read_plp_folder_full",
]
