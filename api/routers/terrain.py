"""The terrain directory (GCS_TERRAIN_DIR): the DEMs scenarios may name as ``terrain.path``.

- ``GET /terrain``: every GeoTIFF in it, with its CRS, size, extent and SHA-256.
- ``GET /terrain/{name}``: one of them.
- ``PUT /terrain/{name}``: upload a GeoTIFF. The body streams into a hidden temporary file in
  the directory (at most GCS_TERRAIN_MAX_BYTES: a larger Content-Length is 413 before anything
  is read), is opened with rasterio and checked as the resampler will use it, and only then
  takes its name (an atomic rename). A bad file is 422 and leaves nothing behind. The name is a
  plain file name (letters, digits, ``._-``, ending .tif or .tiff); ``..``, an absolute path or a
  symlink at the name is 403 and nothing outside the directory is opened or written.
  ``If-None-Match: *`` makes it create-only (412 when the name exists).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import re
import stat
import uuid
from pathlib import Path, PurePosixPath
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, HTTPException, Request, Response
from pydantic import BaseModel, Field

from api.deps import get_settings
from api.errors import InvalidInput, issue
from api.settings import Settings
from gcs_planner import dem
from gcs_planner.errors import ScenarioError, TerrainAccessError, TerrainError

router = APIRouter(tags=["terrain"])
SettingsDep = Annotated[Settings, Depends(get_settings)]

#: A name PUT may create: a plain file name, no directories, a GeoTIFF suffix.
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*\.tiff?$", re.IGNORECASE)
MAX_NAME_CHARS = 128
SUFFIXES = (".tif", ".tiff")


class TerrainFile(BaseModel):
    """A DEM in the terrain directory, as scenarios name it (``terrain.path``)."""

    name: str = Field(description="The file's path in the terrain directory.")
    size_bytes: int = Field(description="File size.")
    modified: float = Field(description="Last modification, seconds since 1970 (UTC).")
    sha256: str | None = Field(None, description="SHA-256 of the file's content.")
    crs: str | None = Field(None, description="The raster's coordinate reference system.")
    width: int | None = Field(None, description="Pixels per row.")
    height: int | None = Field(None, description="Rows.")
    bands: int | None = Field(None, description="Bands (terrain.band picks one; default 1).")
    dtype: str | None = Field(None, description="Pixel type of band 1.")
    nodata: float | None = Field(None, description="Band 1's nodata value, if any.")
    pixel_size: tuple[float, float] | None = Field(
        None, description="Pixel width and height in the CRS's units.")
    bounds: tuple[float, float, float, float] | None = Field(
        None, description="Extent in the CRS: left, bottom, right, top.")
    bounds_wgs84: tuple[float, float, float, float] | None = Field(
        None, description="Extent as WGS-84 degrees: west, south, east, north (of the "
        "corners).")
    error: str | None = Field(None, description="Why the file cannot serve as terrain (then "
                              "the fields above it are null).")


class TerrainList(BaseModel):
    configured: bool = Field(description="Whether the service has a terrain directory "
                             "(GCS_TERRAIN_DIR).")
    files: list[TerrainFile] = Field(description="The GeoTIFFs in it, by name.")


_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: {"description": "The service needs an API key (X-API-Key or a bearer token)."},
    422: {"description": "The name is not a usable file name (too long, ...)."},
    403: {"description": "The name leads outside the terrain directory (absolute, `..`, a "
          "symlink), or the service has none."},
    404: {"description": "No such file."},
}


def _root(settings: Settings) -> Path:
    if settings.terrain_dir is None:
        raise TerrainAccessError("this service has no terrain directory (GCS_TERRAIN_DIR)")
    return Path(settings.terrain_dir)


def _describe(root: Path, name: str) -> TerrainFile:
    """A file's entry; a file that is not a usable GeoTIFF gets its reason in ``error``."""
    located = dem.DemFile(root / name, name, confined_root=root)
    try:
        with dem.open_dem(located) as fd:
            st = os.fstat(fd)
            base: dict[str, Any] = {"name": name, "size_bytes": st.st_size,
                                    "modified": st.st_mtime}
            try:
                info = dem.inspect_dem(fd, name)
            except TerrainError as exc:
                return TerrainFile(**base, error=getattr(exc, "message", str(exc)))
            return TerrainFile(**base, sha256=dem.file_sha256(fd), crs=info.crs,
                               width=info.width, height=info.height, bands=info.bands,
                               dtype=info.dtype, nodata=info.nodata, pixel_size=info.pixel_size,
                               bounds=info.bounds, bounds_wgs84=info.bounds_wgs84)
    except ScenarioError as exc:
        if "no such file" in exc.message:
            raise HTTPException(404, f"no terrain file {name!r}") from None
        st = os.lstat(root / name)
        return TerrainFile(name=name, size_bytes=st.st_size, modified=st.st_mtime,
                           error=exc.message)


def _names(root: Path) -> list[str]:
    """GeoTIFF names under ``root`` (subdirectories too), symlinked directories not entered,
    hidden entries (uploads in progress) left out."""
    found = []
    for folder, dirs, files in os.walk(root, followlinks=False):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        for file in files:
            if not file.startswith(".") and file.lower().endswith(SUFFIXES):
                found.append(str(PurePosixPath(Path(folder, file).relative_to(root))))
    return sorted(found)


@router.get("/terrain", operation_id="list_terrain", response_model=TerrainList,
            summary="List the DEMs scenarios may use",
            responses={401: _RESPONSES[401]})
async def list_terrain(settings: SettingsDep) -> TerrainList:
    """Every GeoTIFF in the terrain directory with its CRS, extent and hash (a symlink or an
    unreadable file is listed with its ``error``, not followed)."""
    if settings.terrain_dir is None:
        return TerrainList(configured=False, files=[])
    root = Path(settings.terrain_dir)

    def scan() -> list[TerrainFile]:
        entries = []
        for name in _names(root):
            try:
                entries.append(_describe(root, name))
            except (HTTPException, TerrainAccessError, OSError) as exc:
                with contextlib.suppress(OSError):
                    st = os.lstat(root / name)
                    reason = ("a symlink: not read" if stat.S_ISLNK(st.st_mode)
                              else str(getattr(exc, "detail", exc)))
                    entries.append(TerrainFile(name=name, size_bytes=st.st_size,
                                               modified=st.st_mtime, error=reason))
        return entries

    return TerrainList(configured=True, files=await asyncio.to_thread(scan))


@router.get("/terrain/{name:path}", operation_id="get_terrain", response_model=TerrainFile,
            summary="Describe one DEM", responses=_RESPONSES)
async def get_terrain(name: str, settings: SettingsDep) -> TerrainFile:
    """One file of the terrain directory (the same checks as a scenario's terrain.path)."""
    root = _root(settings)
    try:
        dem.check_name(name, field="name")
    except ScenarioError as exc:
        raise InvalidInput([issue(["path", "name"], exc.message)]) from None
    return await asyncio.to_thread(_describe, root, name)


def _check_new_name(name: str) -> None:
    try:
        dem.check_name(name, field="name")  # absolute, '..': 403 (TerrainAccessError)
    except ScenarioError as exc:
        raise InvalidInput([issue(["path", "name"], exc.message)]) from None
    if len(name) > MAX_NAME_CHARS:
        raise InvalidInput([issue(["path", "name"], f"is {len(name)} characters long; at most "
                                  f"{MAX_NAME_CHARS}")])
    if "/" in name:
        raise InvalidInput([issue(["path", "name"], "uploads go straight into the terrain "
                                  "directory: a file name without '/'")])
    if not NAME.match(name):
        raise InvalidInput([issue(["path", "name"], "a file name of letters, digits, '.', '_' "
                                  "and '-', starting with a letter or digit and ending in .tif "
                                  "or .tiff")])


@router.put(
    "/terrain/{name:path}", operation_id="put_terrain", response_model=TerrainFile,
    status_code=201, summary="Upload a DEM (GeoTIFF)",
    openapi_extra={"requestBody": {"required": True, "content": {
        "image/tiff": {"schema": {"type": "string", "format": "binary"}},
        "application/octet-stream": {"schema": {"type": "string", "format": "binary"}}}}},
    responses={**_RESPONSES, 200: {"description": "Replaced the file of that name."},
               201: {"description": "Created."},
               412: {"description": "If-None-Match: * and the name exists."},
               413: {"description": "Larger than GCS_TERRAIN_MAX_BYTES."},
               422: {"description": "Not a GeoTIFF the terrain can use (nothing is kept), or "
                     "a bad name."}},
)
async def put_terrain(name: str, request: Request, response: Response, settings: SettingsDep,
                      if_none_match: Annotated[str | None, Header()] = None) -> TerrainFile:
    """Store a GeoTIFF under ``name`` once rasterio has read it as the resampler will."""
    root = _root(settings)
    _check_new_name(name)
    cap = settings.terrain_max_bytes
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > cap:
        raise _too_large(cap)
    directory = os.open(root, os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0))
    temporary = f".upload-{uuid.uuid4().hex}.part"
    kept = False
    try:
        existed = _existing(directory, name)
        if existed and if_none_match is not None and if_none_match.strip() == "*":
            raise HTTPException(412, f"{name!r} exists (If-None-Match: *)")
        fd = os.open(temporary, os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
                     | getattr(os, "O_CLOEXEC", 0), 0o640, dir_fd=directory)
        try:
            size = 0
            async for chunk in request.stream():
                size += len(chunk)
                if size > cap:
                    raise _too_large(cap)
                await asyncio.to_thread(_write_all, fd, chunk)
            if size == 0:
                raise InvalidInput([issue(["body"], "empty body: send the GeoTIFF's bytes")])
            try:
                info = await asyncio.to_thread(dem.inspect_dem, fd, name)
            except TerrainError as exc:
                raise InvalidInput([issue(["body"], getattr(exc, "message", str(exc)),
                                          "terrain")]) from None
            os.fsync(fd)
            sha = dem.file_sha256(fd)
            st = os.fstat(fd)
        finally:
            os.close(fd)
        existed = _existing(directory, name)  # again: it may have appeared meanwhile
        if existed and if_none_match is not None and if_none_match.strip() == "*":
            raise HTTPException(412, f"{name!r} exists (If-None-Match: *)")
        os.replace(temporary, name, src_dir_fd=directory, dst_dir_fd=directory)
        kept = True
        os.fsync(directory)
    finally:
        if not kept:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(temporary, dir_fd=directory)
        os.close(directory)
    response.status_code = 200 if existed else 201
    response.headers["Location"] = f"/terrain/{name}"
    return TerrainFile(name=name, size_bytes=st.st_size, modified=st.st_mtime, sha256=sha,
                       crs=info.crs, width=info.width, height=info.height, bands=info.bands,
                       dtype=info.dtype, nodata=info.nodata, pixel_size=info.pixel_size,
                       bounds=info.bounds, bounds_wgs84=info.bounds_wgs84)


def _existing(directory: int, name: str) -> bool:
    """Whether ``name`` exists as a plain file; a symlink or anything else there is refused."""
    try:
        st = os.stat(name, dir_fd=directory, follow_symlinks=False)
    except FileNotFoundError:
        return False
    if stat.S_ISLNK(st.st_mode):
        raise TerrainAccessError(f"name: {name!r} is a symlink in the terrain directory; it is "
                                 "not written through or replaced")
    if not stat.S_ISREG(st.st_mode):
        raise TerrainAccessError(f"name: {name!r} is not a plain file")
    return True


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        view = view[written:]


def _too_large(cap: int) -> InvalidInput:
    message = f"the GeoTIFF exceeds {cap} bytes (GCS_TERRAIN_MAX_BYTES)"
    return InvalidInput([issue(["body"], message, "body_too_large")], status=413,
                        detail=message)
