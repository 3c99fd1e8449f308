#pragma once
/// \file xml.h
/// Escaping of text for XML and HTML (3MF model, SVG, the report page).

#include <string>

namespace ctmesh {

/// Escapes &, <, >, " and ' for XML/HTML text and attribute values; control characters other
/// than tab, LF and CR (not allowed in XML 1.0) become spaces.
std::string xml_escape(const std::string& text);

}  // namespace ctmesh
