# Mesh writers, one .h/.cpp pair per format, plus export.{h,cpp} choosing by extension.
