"""The synthetic training set: making it (:mod:`.make`), Canny styles (:mod:`.canny`), a synthetic
frame source for tests (:mod:`.synthetic`) and the torch dataset of training pairs
(:mod:`.torch_dataset`). The torch-free reader is :mod:`linestyle.dataset`."""
