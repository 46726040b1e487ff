"""The IBVS core: camera model, interaction matrices, control laws (pure numpy), and the
Drake systems for feature extraction and control."""
