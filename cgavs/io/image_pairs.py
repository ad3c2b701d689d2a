"""Finding left/right image pairs in folders and globs (no image is read here).

Accepted layouts:

1. ``DIR/left/`` and ``DIR/right/`` sub-folders (the words are matched case-insensitively);
2. one folder holding both cameras' files, told apart by the word ``left``/``right`` in
   the file name (``left01.jpg``, ``right01.jpg``, ``img_left_0001.png`` ...);
3. two globs or folders, ``left='cam0/*.png', right='cam1/*.png'``.

Matching rule, the same for all three: each file gets a *key*, its stem with the first
``left``/``right`` word removed, lower case (``left01.jpg -> '01'``, ``cam0/000.png ->
'000'``). If the two sides share at least one key, files are paired by key and the files
whose key has no partner are counted as unpaired (``left10.jpg`` without ``right10.jpg``).
If no key is shared but both sides have the same number of files, they are paired in
sorted ("natural": ``img2 < img10``) order. Otherwise it is an error.

Frame numbers: a pair matched by name is numbered by its key's position among *all* keys of
both sides in natural order, so a missing image leaves a gap instead of renumbering every
later pair (``left/0001.png`` missing: ``0002`` is still frame 2, stamp ``2 / fps``, as in the
scenes' truth and an MCAP log of them); pairs matched by order are numbered 0, 1, 2, ...

Files that are not images (by extension, see :data:`cgavs.io.images.IMAGE_EXTENSIONS`)
are skipped and counted (``skipped_files``); hidden files (``.DS_Store``) are ignored
without counting; sub-folders are ignored. A folder with both layouts 1 and 2 (``left/``,
``right/`` and also ``left00.png``, ``right00.png`` of its own) is an error asking which are
meant (before, the flat pairs were ignored silently); a folder holding only other
sub-folders (``cam0/``, ``cam1/``) is an error naming them and the ``--left/--right`` that
would take them (before: 'empty folder'). A ``--left``/``--right`` path that exists is
taken as it is, even when it looks like a glob (``img[1].png``).
"""

from __future__ import annotations

import glob
import re
from dataclasses import dataclass
from pathlib import Path

from cgavs.errors import InputError
from cgavs.io.images import IMAGE_EXTENSIONS, is_image_file

_SIDE_WORD = re.compile(r"left|right", re.IGNORECASE)
_DIGITS = re.compile(r"(\d+)")


@dataclass(frozen=True)
class ImagePairs:
    """The result of matching: ``pairs`` of (left, right) paths in order, plus counts.

    ``matched_by`` is ``'name'`` or ``'order'``; ``unmatched_left``/``unmatched_right``
    list the files that found no partner; ``indices`` the frame number of each pair (see the
    module docstring; empty: ``0, 1, 2, ...``).
    """

    pairs: tuple[tuple[Path, Path], ...]
    unmatched_left: tuple[Path, ...]
    unmatched_right: tuple[Path, ...]
    skipped_files: int
    matched_by: str
    description: str
    indices: tuple[int, ...] = ()

    def index(self, k: int) -> int:
        """The frame number of pair ``k``."""
        return self.indices[k] if self.indices else k


def natural_key(text: str) -> tuple[tuple[int, int | str], ...]:
    """Sort key that orders embedded numbers numerically (``img2`` before ``img10``)."""
    return tuple(
        (0, int(part)) if part.isdigit() else (1, part.lower())
        for part in _DIGITS.split(text)
        if part
    )


def pair_key(path: Path) -> str:
    """The matching key of a file: its stem without the first ``left``/``right``, lower case."""
    return _SIDE_WORD.sub("", path.stem, count=1).lower()


def _visible_files(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")]


def _images_in(folder: Path) -> tuple[list[Path], int]:
    """Image files in ``folder`` (natural order) and the number of non-image files."""
    if not folder.exists():
        raise InputError(folder, "no such folder")
    if not folder.is_dir():
        raise InputError(folder, "not a folder")
    files = _visible_files(folder)
    if not files:
        raise InputError(folder, "empty folder")
    images = sorted((p for p in files if is_image_file(p)), key=lambda p: natural_key(p.name))
    if not images:
        logs = sorted(p.name for p in files if p.suffix.lower() == ".mcap")
        hint = (f"; a recording folder (rosbag2)? give its log: {folder / logs[0]}" if len(logs) == 1
                else f"; it holds MCAP logs ({', '.join(logs)}): give one of them" if logs else "")
        raise InputError(
            folder,
            f"no image files ({', '.join(sorted(IMAGE_EXTENSIONS))}) among {len(files)} files{hint}",
        )
    return images, len(files) - len(images)


def _glob_images(pattern: str) -> tuple[list[Path], int]:
    """Image files matching a glob (or in a folder given instead of a glob). A path that
    exists is taken as it is, before glob expansion: ``br/L/img[1].png`` is that file (as a
    glob, ``[1]`` would match ``img1.png`` only: 'no files match this pattern')."""
    if not glob.has_magic(pattern) or Path(pattern).exists():
        path = Path(pattern)
        if path.is_dir() or not path.exists():
            return _images_in(path)
        matches = [path]
    else:
        matches = [Path(p) for p in glob.glob(pattern, recursive=True)]
        matches = [p for p in matches if p.is_file()]
        if not matches:
            raise InputError(pattern, "no files match this pattern")
    images = sorted((p for p in matches if is_image_file(p)), key=lambda p: natural_key(str(p)))
    if not images:
        raise InputError(pattern, f"no image files among the {len(matches)} matching files")
    return images, len(matches) - len(images)


def match_pairs(
    left: list[Path], right: list[Path], *, where: str, skipped: int = 0
) -> ImagePairs:
    """Pair two naturally sorted file lists by key, else by order (see module docstring)."""
    left_keys = {pair_key(p): p for p in left}
    right_keys = {pair_key(p): p for p in right}
    common = left_keys.keys() & right_keys.keys()
    if common:
        for side, files, keys in (("left", left, left_keys), ("right", right, right_keys)):
            if len(keys) != len(files):
                raise InputError(
                    where, f"two {side} images have the same name after removing 'left/right'"
                    " (e.g. same stem with different extensions)"
                )
        ordered = sorted(common, key=natural_key)
        pairs = tuple((left_keys[k], right_keys[k]) for k in ordered)
        position = {k: i for i, k in enumerate(sorted(left_keys.keys() | right_keys.keys(), key=natural_key))}
        indices = tuple(position[k] for k in ordered)
        un_l = tuple(p for k, p in left_keys.items() if k not in common)
        un_r = tuple(p for k, p in right_keys.items() if k not in common)
        how = "name"
    elif len(left) == len(right):
        pairs = tuple(zip(left, right, strict=True))
        un_l, un_r = (), ()
        indices = ()
        how = "order"
    else:
        raise InputError(
            where,
            f"left and right file names do not match (e.g. {left[0].name!r} vs "
            f"{right[0].name!r}) and the counts differ ({len(left)} left, {len(right)} right),"
            " so the images cannot be paired",
        )
    text = f"{where}: {len(pairs)} image pairs (matched by {how})"
    if un_l or un_r:
        text += f", {len(un_l)} left and {len(un_r)} right without partner"
    if skipped:
        text += f", {skipped} non-image files skipped"
    return ImagePairs(pairs, un_l, un_r, skipped, how, text, indices)


def _side_folders(folder: Path) -> tuple[Path, Path] | None:
    subdirs = {p.name.lower(): p for p in folder.iterdir() if p.is_dir()}
    if "left" in subdirs and "right" in subdirs:
        return subdirs["left"], subdirs["right"]
    return None


def _flat_sides(folder: Path) -> tuple[int, int] | None:
    """``(left, right)`` counts of the image files in ``folder`` itself named left*/right*
    (layout 2) when there are some of both, else ``None``."""
    counts = {"left": 0, "right": 0}
    for p in _visible_files(folder):
        word = _SIDE_WORD.search(p.stem) if is_image_file(p) else None
        if word is not None:
            counts[word.group(0).lower()] += 1
    return (counts["left"], counts["right"]) if counts["left"] and counts["right"] else None


def _only_subfolders(folder: Path) -> str:
    """The message for a folder holding sub-folders but no files, none named left/right (was
    'empty folder' for ``cam/`` holding ``cam0/`` and ``cam1/``)."""
    names = sorted((p.name for p in folder.iterdir() if p.is_dir()), key=natural_key)
    shown = ", ".join(f"{n}/" for n in names[:4]) + (", ..." if len(names) > 4 else "")
    text = (f"holds only {len(names)} sub-folder{'s' if len(names) != 1 else ''} ({shown}), no files; "
            "expected left/ and right/ sub-folders or image files named left*/right*")
    if len(names) == 2:
        a, b = (folder / n for n in names)
        text += f"; for these, give --left '{a}/*' --right '{b}/*'"
    return text


def find_image_pairs(
    input: str | Path | None = None, *, left: str | None = None, right: str | None = None
) -> ImagePairs:
    """List the stereo pairs of a folder (layouts 1 and 2) or of two globs (layout 3).

    Raises :class:`cgavs.errors.InputError` for a missing or empty folder, no image
    files, unpairable names, or a bad combination of arguments.
    """
    if input is not None:
        if left is not None or right is not None:
            raise InputError(input, "give either a folder or --left/--right globs, not both")
        folder = Path(input)
        if not folder.exists():
            raise InputError(folder, "no such file or folder")
        if not folder.is_dir():
            raise InputError(folder, "not a folder (expected left/ and right/ or an .mcap log)")
        sides = _side_folders(folder)
        subdirs = {p.name.lower() for p in folder.iterdir() if p.is_dir()}
        if (sides is None and subdirs & {"left", "right"}
                and not any(is_image_file(p) for p in _visible_files(folder))):
            have, missing = ("left", "right") if "left" in subdirs else ("right", "left")
            raise InputError(folder, f"has a {have}/ sub-folder but no {missing}/ sub-folder")
        if sides is None and subdirs and not _visible_files(folder):
            raise InputError(folder, _only_subfolders(folder))
        if sides is not None:
            flat = _flat_sides(folder)
            if flat is not None:
                raise InputError(folder, f"holds left/ and right/ sub-folders and also {flat[0]} left and "
                                         f"{flat[1]} right image files of its own: which are the pairs? "
                                         f"give --left/--right (e.g. --left '{sides[0]}/*' --right "
                                         f"'{sides[1]}/*') or move one set away")
            left_images, skip_l = _images_in(sides[0])
            right_images, skip_r = _images_in(sides[1])
            return match_pairs(left_images, right_images, where=str(folder), skipped=skip_l + skip_r)
        images, skipped = _images_in(folder)
        left_images, right_images, other = [], [], 0
        for p in images:
            word = _SIDE_WORD.search(p.stem)
            if word is None:
                other += 1
            elif word.group(0).lower() == "left":
                left_images.append(p)
            else:
                right_images.append(p)
        if not left_images or not right_images:
            raise InputError(
                folder,
                "expected left/ and right/ sub-folders or image files named left*/right* "
                f"(found {len(left_images)} left and {len(right_images)} right images)",
            )
        return match_pairs(left_images, right_images, where=str(folder), skipped=skipped + other)
    if left is None or right is None:
        raise InputError(None, "give an input folder or .mcap log, or both --left and --right")
    left_images, skip_l = _glob_images(str(left))
    right_images, skip_r = _glob_images(str(right))
    return match_pairs(
        left_images, right_images, where=f"{left} + {right}", skipped=skip_l + skip_r
    )
