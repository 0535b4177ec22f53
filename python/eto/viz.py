"""Pictures of matches for notebooks (matplotlib)."""
import numpy as np


def plot_matches(image0, image1, result, ax=None, max_lines=1000, cmap="turbo", linewidth=0.6):
    """Draws both images side by side and one line per match, coloured by confidence (blue
    low, red high); at most `max_lines` lines, the most confident. Images are paths or arrays
    (as eto.Matcher.match takes them). Returns the matplotlib Axes."""
    import matplotlib.pyplot as plt

    from . import load_image

    a = load_image(image0) if not isinstance(image0, np.ndarray) else image0
    b = load_image(image1) if not isinstance(image1, np.ndarray) else image1
    if a.dtype != np.uint8:
        a = (np.clip(a, 0, 1) * 255).astype(np.uint8)
    if b.dtype != np.uint8:
        b = (np.clip(b, 0, 1) * 255).astype(np.uint8)
    gray = lambda x: x if x.ndim == 3 else np.repeat(x[..., None], 3, axis=2)
    a, b = gray(a), gray(b)
    h = max(a.shape[0], b.shape[0])
    canvas = np.zeros((h, a.shape[1] + b.shape[1], 3), np.uint8)
    canvas[:a.shape[0], :a.shape[1]] = a
    canvas[:b.shape[0], a.shape[1]:] = b
    if ax is None:
        _, ax = plt.subplots(figsize=(12, 12 * h / canvas.shape[1]))
    ax.imshow(canvas)
    ax.set_axis_off()
    order = np.argsort(-result.confidence)[:max_lines]
    colours = plt.get_cmap(cmap)(result.confidence[order])
    for (x0, y0), (x1, y1), c in zip(result.keypoints0[order], result.keypoints1[order], colours):
        ax.plot([x0, x1 + a.shape[1]], [y0, y1], color=c, linewidth=linewidth)
    ax.set_title(f"{len(result)} matches")
    return ax
