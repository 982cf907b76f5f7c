"""Files: one atomic writer with one permission policy (:mod:`posturob_mj.io.atomic`)."""
