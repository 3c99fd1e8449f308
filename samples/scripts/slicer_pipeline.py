#!/usr/bin/env python3
"""The reference of issue 26: a 3D-Slicer-style bone surface made with VTK alone.

Binary labelmap (value >= threshold) -> vtkDiscreteFlyingEdges3D -> vtkWindowedSincPolyDataFilter
(20 iterations, pass band 0.01, normalised coordinates, as Slicer's segmentation smoothing)
-> vtkPolyDataNormals -> binary STL. Reads NRRD/NHDR (vtkNrrdReader) or a DICOM folder
(vtkDICOMImageReader). Prints one line: wall seconds (read to written), triangles, peak RSS.

    python3 samples/scripts/slicer_pipeline.py VOLUME --threshold HU -o out.stl
(python3-vtk9 installs the bindings for the system /usr/bin/python3.)
"""
import argparse
import os
import resource
import sys
import time

from vtkmodules.vtkFiltersCore import vtkPolyDataNormals, vtkWindowedSincPolyDataFilter
from vtkmodules.vtkFiltersGeneral import vtkDiscreteFlyingEdges3D
from vtkmodules.vtkImagingCore import vtkImageThreshold
from vtkmodules.vtkIOGeometry import vtkSTLWriter
from vtkmodules.vtkIOImage import vtkDICOMImageReader, vtkNrrdReader


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("volume", help="NRRD/NHDR file or DICOM folder")
    ap.add_argument("--threshold", type=float, required=True, help="bone: value >= this (HU)")
    ap.add_argument("-o", "--output", required=True, help="output STL")
    ap.add_argument("--iterations", type=int, default=20, help="windowed-sinc iterations (default 20)")
    ap.add_argument("--passband", type=float, default=0.01, help="windowed-sinc pass band (default 0.01)")
    args = ap.parse_args()

    start = time.perf_counter()
    if os.path.isdir(args.volume):
        reader = vtkDICOMImageReader()
        reader.SetDirectoryName(args.volume)
    else:
        reader = vtkNrrdReader()
        reader.SetFileName(args.volume)
    reader.Update()
    if reader.GetOutput().GetNumberOfPoints() == 0:
        print(f"{args.volume}: no voxels read", file=sys.stderr)
        return 2

    # The labelmap: 1 where value >= threshold, else 0 (unsigned char, as Slicer's segment).
    label = vtkImageThreshold()
    label.SetInputConnection(reader.GetOutputPort())
    label.ThresholdByUpper(args.threshold)
    label.SetInValue(1)
    label.SetOutValue(0)
    label.SetOutputScalarTypeToUnsignedChar()

    surface = vtkDiscreteFlyingEdges3D()
    surface.SetInputConnection(label.GetOutputPort())
    surface.SetValue(0, 1)
    surface.ComputeNormalsOff()
    surface.ComputeGradientsOff()
    surface.ComputeScalarsOff()

    smooth = vtkWindowedSincPolyDataFilter()
    smooth.SetInputConnection(surface.GetOutputPort())
    smooth.SetNumberOfIterations(args.iterations)
    smooth.SetPassBand(args.passband)
    smooth.BoundarySmoothingOff()
    smooth.FeatureEdgeSmoothingOff()
    smooth.NonManifoldSmoothingOn()
    smooth.NormalizeCoordinatesOn()

    normals = vtkPolyDataNormals()
    normals.SetInputConnection(smooth.GetOutputPort())
    normals.SplittingOff()
    normals.ConsistencyOn()
    normals.AutoOrientNormalsOff()

    writer = vtkSTLWriter()
    writer.SetInputConnection(normals.GetOutputPort())
    writer.SetFileName(args.output)
    writer.SetFileTypeToBinary()
    writer.Write()
    seconds = time.perf_counter() - start

    triangles = normals.GetOutput().GetNumberOfPolys()
    rss_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"slicer-style pipeline: {seconds:.2f} s wall, {triangles} triangles, peak RSS {rss_mib:.0f} MiB, "
          f"{1000.0 * seconds / max(triangles, 1):.4f} s per 1000 triangles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
