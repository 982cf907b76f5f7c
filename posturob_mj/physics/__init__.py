"""The robot's physics: parameters, the Lagrangian model and its outputs, the document's S-function
(``seed``), linearization, and the MJCF model built from the same parameters."""
