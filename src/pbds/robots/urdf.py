"""placeholder"""


def from_urdf(path, tip=None):
    raise NotImplementedError
