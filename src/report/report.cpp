// The HTML report page (report.h). Plain string building: the page is small and its structure
// fixed; every piece of text that comes from outside is escaped with xml_escape() of core/xml.h, and
// the embedded JSON is made safe for a <script> element by escaping '<' (so "</script>" cannot
// appear inside it).

#include "report/report.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <locale>
#include <map>
#include <sstream>

#include "core/atomic_file.h"
#include "core/errors.h"
#include "render/render.h"
#include "report/viewer_js.h"

namespace ctmesh::report {

namespace {

using ctmesh::xml_escape;

std::string num(double v) {
  if (!std::isfinite(v)) return std::isnan(v) ? "NaN" : (v > 0 ? "inf" : "-inf");
  std::ostringstream s;
  s.imbue(std::locale::classic());
  s << std::setprecision(6) << v;
  return s.str();
}

bool is_scalar(const nlohmann::json& v) { return !v.is_object() && !v.is_array(); }

std::string scalar_html(const nlohmann::json& v) {
  if (v.is_null()) return "<span class=\"null\">&#8212;</span>";
  if (v.is_boolean()) return v.get<bool>() ? "yes" : "no";
  if (v.is_number_integer() || v.is_number_unsigned()) return v.dump();
  if (v.is_number_float()) return num(v.get<double>());
  if (v.is_string()) return xml_escape(v.get<std::string>());
  return xml_escape(v.dump());
}

// Flattens nested objects of one row to dotted keys; arrays and scalars stay as they are.
void flatten(const nlohmann::json& v, const std::string& prefix, std::vector<std::pair<std::string, nlohmann::json>>& out) {
  for (auto it = v.begin(); it != v.end(); ++it) {
    const std::string key = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object() && !it->empty())
      flatten(*it, key, out);
    else
      out.emplace_back(key, *it);
  }
}

std::string value_html(const nlohmann::json& v, const ReportParams& p);

std::string array_html(const nlohmann::json& a, const ReportParams& p) {
  if (a.empty()) return "<span class=\"null\">[]</span>";
  bool all_objects = true, all_scalars = true;
  for (const auto& e : a) {
    all_objects = all_objects && e.is_object();
    all_scalars = all_scalars && is_scalar(e);
  }
  if (all_scalars) {
    std::string s;
    const std::size_t n = std::min(a.size(), p.max_inline_items);
    for (std::size_t i = 0; i < n; ++i) s += (i ? ", " : "") + scalar_html(a[i]);
    if (n < a.size()) s += ", &#8230; (" + std::to_string(a.size()) + " items)";
    return "<span class=\"list\">" + s + "</span>";
  }
  if (all_objects) {
    // One row per element, the union of the (flattened) keys as columns in first-seen order.
    std::vector<std::string> columns;
    std::map<std::string, std::size_t> seen;
    std::vector<std::map<std::string, nlohmann::json>> rows;
    for (const auto& e : a) {
      std::vector<std::pair<std::string, nlohmann::json>> flat;
      flatten(e, "", flat);
      std::map<std::string, nlohmann::json> row;
      for (auto& [k, v] : flat) {
        if (!seen.count(k)) {
          seen[k] = columns.size();
          columns.push_back(k);
        }
        row[k] = v;
      }
      rows.push_back(std::move(row));
    }
    // JSON objects carry no key order (nlohmann::json sorts keys): put the columns that name a row first.
    std::stable_partition(columns.begin(), columns.end(), [](const std::string& c) {
      return c == "name" || c == "label" || c == "method" || c == "mesh" || c == "input" || c == "file";
    });
    std::string s = "<table class=\"rows\"><thead><tr>";
    for (const auto& c : columns) s += "<th>" + xml_escape(c) + "</th>";
    s += "</tr></thead><tbody>";
    for (const auto& row : rows) {
      s += "<tr>";
      for (const auto& c : columns) {
        const auto it = row.find(c);
        s += it == row.end() ? "<td></td>" : "<td>" + value_html(it->second, p) + "</td>";
      }
      s += "</tr>";
    }
    return s + "</tbody></table>";
  }
  std::string s = "<ol class=\"mixed\">";
  for (const auto& e : a) s += "<li>" + value_html(e, p) + "</li>";
  return s + "</ol>";
}

std::string object_html(const nlohmann::json& o, const ReportParams& p) {
  if (o.empty()) return "<span class=\"null\">{}</span>";
  std::string s = "<table class=\"kv\"><tbody>";
  for (auto it = o.begin(); it != o.end(); ++it)
    s += "<tr><th>" + xml_escape(it.key()) + "</th><td>" + value_html(*it, p) + "</td></tr>";
  return s + "</tbody></table>";
}

std::string value_html(const nlohmann::json& v, const ReportParams& p) {
  if (v.is_object()) return object_html(v, p);
  if (v.is_array()) return array_html(v, p);
  return scalar_html(v);
}

// JSON inside <script type="application/json">: '<' as \u003c keeps "</script>" and "<!--" out.
std::string script_safe(const std::string& json) {
  std::string out;
  out.reserve(json.size());
  for (char c : json) {
    if (c == '<')
      out += "\\u003c";
    else
      out += c;
  }
  return out;
}

std::uint8_t to_srgb_byte(float linear) {
  const double c = std::clamp(static_cast<double>(linear), 0.0, 1.0);
  const double s = c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1.0 / 2.4) - 0.055;
  return static_cast<std::uint8_t>(std::lround(255.0 * s));
}

constexpr const char* kStyle = R"CSS(
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
figure { display: inline-block; margin: 0.5em 1em 0.5em 0; vertical-align: top; }
figcaption { font-size: 0.9em; color: #444; max-width: 720px; }
figure img { border: 1px solid #ddd; max-width: 100%; }
#viewer { border: 1px solid #bbb; cursor: grab; touch-action: none; }
#viewer-buttons button { margin: 0.2em 0.3em 0.2em 0; } #viewer-buttons button.on { font-weight: bold; }
#viewer-status { font-size: 0.8em; color: #666; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.2em 0; }
th, td { border: 1px solid #ccc; padding: 0.15em 0.4em; text-align: left; vertical-align: top; }
table.rows th { background: #f0f0f0; } table.kv > tbody > tr > th { background: #f7f7f7; font-weight: normal; }
.null { color: #999; } .list { font-family: monospace; }
)CSS";

}  // namespace

std::string base64_encode(const std::uint8_t* data, std::size_t size) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((size + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < size; i += 3) {
    const std::uint32_t v = (std::uint32_t{data[i]} << 16) | (std::uint32_t{data[i + 1]} << 8) | data[i + 2];
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i + 1 == size) {
    const std::uint32_t v = std::uint32_t{data[i]} << 16;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == size) {
    const std::uint32_t v = (std::uint32_t{data[i]} << 16) | (std::uint32_t{data[i + 1]} << 8);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

void ReportParams::validate() const {
  auto bad = [](const std::string& field, const std::string& cond, double v) {
    throw InvalidParameter("ReportParams." + field + " = " + num(v) + ": must be " + cond);
  };
  if (viewer_width_px < 64 || viewer_width_px > 4096) bad("viewer_width_px", "in [64, 4096]", viewer_width_px);
  if (viewer_height_px < 64 || viewer_height_px > 4096) bad("viewer_height_px", "in [64, 4096]", viewer_height_px);
  if (max_inline_items < 1) bad("max_inline_items", ">= 1", static_cast<double>(max_inline_items));
}

std::string json_to_html(const nlohmann::json& value, const ReportParams& params) {
  params.validate();
  return value_html(value, params);
}

ReportResult build_report(const ReportContent& content, const ReportParams& params) {
  params.validate();
  const bool viewer = !content.glb.empty();
  if (viewer && (content.glb.size() < 12 || content.glb[0] != 'g' || content.glb[1] != 'l' || content.glb[2] != 'T' ||
                 content.glb[3] != 'F'))
    throw InvalidParameter("build_report: the GLB does not start with the glTF magic 'glTF'");
  for (const auto& l : content.colour_layers) {
    if (l.colours.empty()) throw InvalidParameter("build_report: colour layer '" + l.name + "' has no colours");
    for (const auto& c : l.colours)
      for (float x : c)
        if (!(x >= 0.0f && x <= 1.0f))
          throw InvalidParameter("build_report: colour layer '" + l.name + "' has a component " + num(x) +
                                 " outside [0, 1]");
  }

  ReportResult result;
  ReportReport& rep = result.report;
  std::string& h = result.html;
  h += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
  // No network at view time: the browser refuses every fetch, only inline code and data: images run.
  h += "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; "
       "style-src 'unsafe-inline'; script-src 'unsafe-inline'\">\n";
  h += "<meta name=\"generator\" content=\"ctmesh\">\n";
  h += "<title>" + xml_escape(content.title) + "</title>\n<style>" + kStyle + "</style>\n</head>\n<body>\n";
  h += "<h1>" + xml_escape(content.title) + "</h1>\n";
  for (const auto& n : content.notes) h += "<p>" + xml_escape(n) + "</p>\n";

  if (viewer) {
    rep.has_viewer = true;
    rep.glb_bytes = content.glb.size();
    h += "<h2>3D view</h2>\n<figure id=\"viewer-figure\">\n<canvas id=\"viewer\" width=\"" +
         std::to_string(params.viewer_width_px) + "\" height=\"" + std::to_string(params.viewer_height_px) +
         "\"></canvas>\n<div id=\"viewer-buttons\"></div>\n<div id=\"viewer-legend\"></div>\n"
         "<figcaption>" +
         xml_escape(content.glb_caption.empty() ? std::string("Drag to orbit, wheel to zoom, double-click to reset.")
                                                : content.glb_caption + " Drag to orbit, wheel to zoom, double-click to reset.") +
         "</figcaption>\n<div id=\"viewer-status\" data-status=\"pending\">pending</div>\n</figure>\n";
    nlohmann::json data;
    data["glb"] = base64_encode(content.glb.data(), content.glb.size());
    data["layers"] = nlohmann::json::array();
    for (const auto& l : content.colour_layers) {
      std::vector<std::uint8_t> bytes;
      bytes.reserve(l.colours.size() * 3);
      for (const auto& c : l.colours)
        for (float x : c) bytes.push_back(to_srgb_byte(x));
      data["layers"].push_back({{"name", l.name}, {"legend", l.legend}, {"rgb", base64_encode(bytes.data(), bytes.size())}});
      ++rep.colour_layers;
    }
    h += "<script type=\"application/json\" id=\"viewer-data\">" + script_safe(data.dump()) + "</script>\n";
  }

  if (!content.pictures.empty()) {
    h += "<h2>Renders</h2>\n";
    for (const auto& p : content.pictures) {
      h += "<figure><img alt=\"" + xml_escape(p.caption) + "\" src=\"data:image/png;base64," +
           base64_encode(p.png.data(), p.png.size()) + "\"><figcaption>" + xml_escape(p.caption) +
           "</figcaption></figure>\n";
      ++rep.pictures;
    }
  }
  if (!content.figures.empty()) {
    h += "<h2>Figures</h2>\n";
    for (const auto& f : content.figures) {
      h += "<figure>" + f.svg + "<figcaption>" + xml_escape(f.caption) + "</figcaption></figure>\n";
      ++rep.figures;
    }
  }
  for (const auto& t : content.tables) {
    h += "<h2>" + xml_escape(t.caption) + "</h2>\n" + value_html(t.data, params) + "\n";
    ++rep.tables;
  }
  if (viewer) h += std::string("<script>") + detail::kViewerJs + "</script>\n";
  h += "</body>\n</html>\n";
  rep.html_bytes = h.size();
  return result;
}

void write_report(const std::string& html, const std::filesystem::path& path) {
  write_file_atomically(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(html.data(), static_cast<std::streamsize>(html.size()));
    f.close();
    if (!f) throw IoError(path.string() + ": cannot write the report");
  });
}

nlohmann::json to_json(const ReportReport& r) {
  return {{"html_bytes", r.html_bytes}, {"glb_bytes", r.glb_bytes},   {"tables", r.tables},
          {"figures", r.figures},       {"pictures", r.pictures},     {"colour_layers", r.colour_layers},
          {"has_viewer", r.has_viewer}};
}

}  // namespace ctmesh::report
