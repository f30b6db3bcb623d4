"""Type hints of the `test3r` extension module (python/*.cc)."""

import os
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, os.PathLike]
ImageInput = Union[PathLike, npt.NDArray[np.uint8]]  # a file, or HxWx3 uint8 RGB
Progress = Callable[[str, int, int, float], None]  # (stage, done, total, loss)

class Error(ValueError):
    """A bad input, file or option value, with the CLI's one-line message."""

class Prompts:
    """Test3R visual prompts [L, Np, D]."""
    @property
    def tokens(self) -> npt.NDArray[np.float32]: ...
    @property
    def variant(self) -> str: ...
    @property
    def order(self) -> str: ...
    @property
    def length(self) -> int: ...
    @property
    def losses(self) -> List[float]: ...
    @property
    def consistency_before(self) -> float: ...
    @property
    def consistency_after(self) -> float: ...
    @property
    def num_triplets(self) -> int: ...
    def save(self, path: PathLike) -> None: ...
    @staticmethod
    def load(path: PathLike, model: Optional["Model"] = None) -> "Prompts": ...

class Model:
    """A DUSt3R network, loaded once.

    Threads: tuning (`tune`, `reconstruct(ttt=True)`) and `set_prompts` / `clear_prompts` have
    the Model alone; `infer`, `reconstruct` and the `prompts` property may run together. A call
    that meets the other kind running in another thread waits until it ends (the GIL is
    released while it waits, and Ctrl-C still raises KeyboardInterrupt there), so an inference
    never sees prompts that are being tuned: `infer` started during a `tune` returns the result
    with the tuned prompts. A call on this Model from inside one of its own progress callbacks
    raises `Error` (the call would deadlock or read half-tuned prompts), except a read inside a
    read (e.g. `prompts` from a plain `reconstruct`'s callback).

    `threads` sets LibTorch's intra-op threads, OpenMP's and OpenBLAS's for the whole process
    (the same N gives the same bits whatever the environment says); None or 0 = the
    environment's, as PyTorch: OMP_NUM_THREADS, else one thread per core.
    """

    def __init__(
        self,
        weights: Optional[PathLike] = None,
        random_init: Optional[PathLike] = None,
        seed: int = 0,
        device: str = "cpu",
        dtype: str = "auto",
        threads: Optional[int] = None,
    ) -> None: ...
    @property
    def config(self) -> Dict[str, Any]: ...
    @property
    def num_parameters(self) -> int: ...
    @property
    def device(self) -> str: ...
    @property
    def dtype(self) -> str: ...
    @property
    def threads(self) -> int:
        """LibTorch's intra-op thread count now (process-wide: the last Model built set it)."""
    @property
    def prompts(self) -> Optional[Prompts]: ...
    def infer(
        self, image1: ImageInput, image2: ImageInput, size: Optional[int] = None
    ) -> Dict[str, npt.NDArray[np.float32]]: ...
    def tune(
        self,
        images: Sequence[ImageInput],
        shallow: bool = False,
        lr: Optional[float] = None,
        epochs: Optional[int] = None,
        accum: Optional[int] = None,
        prompt_length: Optional[int] = None,
        max_triplets: Optional[int] = None,
        seed: Optional[int] = None,
        loss: str = "l1",
        order: str = "paper",
        distinct_sources: bool = False,
        memory: str = "low",
        size: Optional[int] = None,
        progress: Union[None, bool, Progress] = None,
    ) -> Prompts:
        """Test3R prompt tuning on the images, as `test3r tune`; the Model keeps the prompts.

        On any exception (KeyboardInterrupt, an error raised by `progress`, ...) the Model
        keeps exactly the prompts it had before the call. Other threads' calls on
        this Model wait until the tuning ends.
        """
    def set_prompts(self, prompts: Prompts) -> None: ...
    def clear_prompts(self) -> None: ...

class Scene:
    @property
    def pts3d(self) -> List[npt.NDArray[np.float32]]: ...
    @property
    def depth(self) -> List[npt.NDArray[np.float32]]: ...
    @property
    def conf(self) -> List[npt.NDArray[np.float32]]: ...
    @property
    def masks(self) -> List[npt.NDArray[np.bool_]]: ...
    @property
    def rgb(self) -> List[npt.NDArray[np.uint8]]: ...
    @property
    def image_paths(self) -> List[str]: ...
    @property
    def cams_to_world(self) -> npt.NDArray[np.float32]: ...
    @property
    def focals(self) -> npt.NDArray[np.float32]: ...
    @property
    def principal_points(self) -> npt.NDArray[np.float32]: ...
    @property
    def intrinsics(self) -> npt.NDArray[np.float32]: ...
    @property
    def loss_curve(self) -> List[float]: ...
    @property
    def final_loss(self) -> float:
        """The alignment's last loss; 0.0 for the pair viewer (two images: nothing optimised)."""
    @property
    def used_pair_viewer(self) -> bool: ...
    @property
    def seconds(self) -> Dict[str, float]: ...
    @property
    def ttt_consistency(self) -> Optional[Tuple[float, float]]: ...
    def export(
        self,
        out_dir: PathLike,
        viewer: bool = True,
        overwrite: bool = False,
        mesh: bool = False,
        mesh_voxel: float = 0.0,
    ) -> List[str]: ...

def reconstruct(
    model: Model,
    images: Union[PathLike, Sequence[ImageInput]],
    size: Optional[int] = None,
    scene_graph: str = "auto",
    niter: int = 300,
    schedule: str = "cosine",
    lr: float = 0.01,
    min_conf_thr: float = 3.0,
    focal: float = 0.0,
    batch_size: int = 8,
    clean_depth: bool = False,
    mask_sky: bool = False,
    poses: Optional[PathLike] = None,
    ttt: bool = False,
    shallow: bool = False,
    ttt_lr: Optional[float] = None,
    ttt_epochs: Optional[int] = None,
    ttt_accum: Optional[int] = None,
    prompt_length: Optional[int] = None,
    max_triplets: Optional[int] = None,
    ttt_seed: Optional[int] = None,
    ttt_loss: str = "l1",
    prompt_order: str = "paper",
    ttt_memory: str = "low",
    progress: Union[None, bool, Progress] = None,
) -> Scene:
    """Images to an aligned Scene, as `test3r reconstruct`.

    With ttt=True the call tunes the model's prompts first and the model keeps them; it has the
    Model alone while it runs (as `Model.tune`), and on any exception, at any stage, the Model
    keeps exactly the prompts it had before the call.
    """
def metrics(
    pred_points: npt.ArrayLike, gt_points: npt.ArrayLike, icp_threshold: float = 0.1, icp: bool = True
) -> Dict[str, Any]: ...
