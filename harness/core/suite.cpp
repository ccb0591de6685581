#include "octbench/suite.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <sys/file.h>
#include <toml++/toml.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <optional>
#include <set>
#include <sstream>

#include "octbench/architecture.h"
#include "octbench/dataset.h"
#include "octbench/dataset_source.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/representation.h"
#include "octbench/safe_path.h"
#include "octbench/stable_hash.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

// A TOML value as JSON (dates and times as their TOML text), for dataset sources.
nlohmann::json toml_to_json(const toml::node& n) {
  if (const auto* t = n.as_table()) {
    nlohmann::json j = nlohmann::json::object();
    for (const auto& [k, v] : *t) j[std::string(k.str())] = toml_to_json(v);
    return j;
  }
  if (const auto* a = n.as_array()) {
    nlohmann::json j = nlohmann::json::array();
    for (const auto& v : *a) j.push_back(toml_to_json(v));
    return j;
  }
  if (auto v = n.as_string()) return v->get();
  if (auto v = n.as_integer()) return v->get();
  if (auto v = n.as_floating_point()) return v->get();
  if (auto v = n.as_boolean()) return v->get();
  std::ostringstream os;
  n.visit([&](const auto& v) {
    if constexpr (toml::is_date<decltype(v)> || toml::is_time<decltype(v)> ||
                  toml::is_date_time<decltype(v)>)
      os << v;
  });
  return os.str();
}

struct Checker {
  std::string path;
  std::vector<std::string> errors;
  std::string at(const toml::node* n) const {
    if (!n) return path;
    const auto& b = n->source().begin;
    return fmt::format("{}:{}:{}", path, b.line, b.column);
  }
  void error(const toml::node* n, const std::string& msg) { errors.push_back(at(n) + ": " + msg); }
  void keys(const toml::table& t, const std::set<std::string>& allowed, const char* where) {
    for (const auto& [k, v] : t)
      if (!allowed.count(std::string(k.str()))) {
        std::string list;
        for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
        errors.push_back(fmt::format("{}:{}:{}: unknown key '{}' in {} (allowed: {})", path,
                                     k.source().begin.line, k.source().begin.column, k.str(), where,
                                     list));
      }
  }
  // A string or an array of strings.
  std::vector<std::pair<std::string, const toml::node*>> strings(const toml::node* n,
                                                                 const char* key) {
    std::vector<std::pair<std::string, const toml::node*>> out;
    if (!n) return out;
    if (auto s = n->as_string()) {
      out.emplace_back(s->get(), n);
      return out;
    }
    if (auto a = n->as_array()) {
      for (const auto& e : *a) {
        if (auto s = e.as_string())
          out.emplace_back(s->get(), &e);
        else
          error(&e, fmt::format("'{}' entries must be strings", key));
      }
      return out;
    }
    error(n, fmt::format("'{}' must be a string or an array of strings", key));
    return out;
  }
};

std::optional<ParamValue> to_param(const toml::node& n) {
  if (auto b = n.as_boolean()) return ParamValue(b->get());
  if (auto i = n.as_integer()) return ParamValue(static_cast<int64_t>(i->get()));
  if (auto f = n.as_floating_point()) return ParamValue(f->get());
  if (auto s = n.as_string()) return ParamValue(s->get());
  return std::nullopt;
}

std::map<std::string, ParamValue> param_table(Checker& c, const toml::node* n, const char* what,
                                              std::map<std::string, const toml::node*>& where) {
  std::map<std::string, ParamValue> out;
  if (!n) return out;
  auto t = n->as_table();
  if (!t) {
    c.error(n, fmt::format("'{}' must be a table", what));
    return out;
  }
  for (const auto& [k, v] : *t) {
    auto p = to_param(v);
    if (!p) {
      c.error(&v, fmt::format("'{}.{}' must be a number, string or boolean", what, k.str()));
      continue;
    }
    out[std::string(k.str())] = *p;
    where[std::string(k.str())] = &v;
  }
  return out;
}

void apply_training(Checker& c, const toml::node* n, TrainOptions& o) {
  if (!n) return;
  auto t = n->as_table();
  if (!t) {
    c.error(n, "'training' must be a table");
    return;
  }
  c.keys(*t,
         {"epochs", "lr", "batch", "patience", "max_drops", "variant", "ema", "time_budget_s",
          "precision"},
         "training");
  if (auto v = (*t)["variant"].value<std::string>()) {
    try {
      o.variant(*v);
    } catch (const InputError& e) {
      c.error(t->get("variant"), e.what());
    }
  }
  auto num = [&](const char* k, double lo, double hi, auto set) {
    const toml::node* x = t->get(k);
    if (!x) return;
    std::optional<double> v;
    if (auto i = x->as_integer())
      v = static_cast<double>(i->get());
    else if (auto f = x->as_floating_point())
      v = f->get();
    if (!v) {
      c.error(x, fmt::format("'training.{}' must be a number", k));
      return;
    }
    if (!(*v >= lo && *v <= hi)) {  // NaN fails both comparisons
      c.error(x, fmt::format("'training.{}' = {} is out of range [{}, {}]", k, *v, lo, hi));
      return;
    }
    set(*v);
  };
  num("epochs", 1, 1e6, [&](double v) { o.max_epochs = static_cast<int64_t>(v); });
  num("lr", 1e-12, 1e3, [&](double v) { o.lr = v; });
  num("batch", 1, 4096, [&](double v) { o.batch = static_cast<int64_t>(v); });
  num("patience", 0, 1e6, [&](double v) { o.patience = static_cast<int64_t>(v); });
  num("max_drops", 0, 100, [&](double v) { o.max_drops = static_cast<int64_t>(v); });
  num("time_budget_s", 0, 1e9, [&](double v) { o.time_budget_s = v; });
  if (const toml::node* e = t->get("ema")) {
    if (auto b = e->as_boolean())
      o.ema = b->get();
    else
      c.error(e, "'training.ema' must be true or false");
  }
  if (const toml::node* p = t->get("precision")) {
    auto v = p->value<std::string>();
    if (v && (*v == "fp32" || *v == "bf16"))
      o.precision = *v;
    else
      c.error(p, "'training.precision' must be \"fp32\" or \"bf16\"");
  }
}

struct Scale {
  std::optional<int64_t> count, size, epochs;
  std::optional<double> width;
};

Scale builtin_scale(const std::string& s) {
  if (s == "smoke") return {60, 32, 2, 0.25};
  if (s == "lite") return {600, 32, 30, 0.5};
  return {};
}

std::string sanitize(std::string s) {
  for (auto& ch : s)
    if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '-' && ch != '_' && ch != '.' &&
        ch != '=')
      ch = '_';
  return s;
}

// A cell's dataset must be one the suite defines.
bool known_dataset(Checker& c, const Suite& s, const std::string& name, const toml::node* where) {
  if (s.datasets.count(name)) return true;
  std::string list;
  for (const auto& [k, v] : s.datasets) list += (list.empty() ? "" : ", ") + k;
  c.error(where,
          fmt::format("unknown dataset '{}' (defined: {})", name, list.empty() ? "none" : list));
  return false;
}

// Cells of a method that is not a CNN (the classical baseline): dataset ×
// method parameters. Such methods are deterministic, so they run once, with
// the first seed; architecture and representation do not apply.
void add_method_cells(Checker& c, Suite& s, const toml::table& t, const toml::node& node,
                      const std::string& method, const std::vector<int64_t>& seeds,
                      std::set<std::string>& names) {
  const auto* me = methods().find(method);
  if (!me) {
    c.error(t.get("method"), methods().unknown_message(method));
    return;
  }
  for (const char* k : {"architecture", "representation", "split", "architecture_params",
                        "representation_params", "training"})
    if (t.get(k))
      c.error(t.get(k),
              fmt::format("'{}' does not apply to method '{}' (it is not a CNN)", k, method));
  std::map<std::string, const toml::node*> where;
  auto mp = param_table(c, t.get("method_params"), "method_params", where);
  std::vector<ParamIssue> issues;
  resolve_params(me->params, mp, issues);
  for (const auto& i : issues)
    c.error(where.count(i.key) ? where[i.key] : t.get("method"),
            "method '" + method + "': " + i.message);
  int64_t seed = seeds.empty() ? 1 : seeds.front();
  if (auto a = t["seeds"].as_array(); a && !a->empty()) seed = (*a)[0].value_or(seed);
  auto dsets = c.strings(t.get("dataset"), "dataset");
  if (dsets.empty()) c.error(&node, "[[cells]] needs 'dataset'");
  std::string kv;
  for (const auto& [k, v] : mp) kv += (kv.empty() ? "" : ",") + k + "=" + format_value(v);
  for (const auto& [dn, dnode] : dsets) {
    if (!known_dataset(c, s, dn, dnode)) continue;
    SuiteCell cell;
    cell.dataset = dn;
    cell.method = method;
    cell.method_params = mp;
    cell.train.seed = static_cast<uint64_t>(seed);
    cell.name =
        sanitize(fmt::format("{}-{}{}-s{}", dn, method, kv.empty() ? "" : "[" + kv + "]", seed));
    cell.key = {{"dataset", dn},
                {"method", method},
                {"method_params", kv},
                {"architecture", method},
                {"architecture_params", kv},
                {"representation", "features"},
                {"representation_params", ""},
                {"split", "6d"}};
    if (!names.insert(cell.name).second)
      c.error(&node, fmt::format("cell '{}' is defined twice", cell.name));
    else
      s.cells.push_back(cell);
  }
}

// [[tables]] and [[references]]: checked here, rendered by the reporters.
// The entries of an array of tables [[key]] with their nodes; an entry that
// is not a table is reported and left out. nullopt (reported) when `key` is
// there but not an array of tables; empty when absent.
std::optional<std::vector<std::pair<const toml::table*, const toml::node*>>> array_of_tables(
    Checker& c, const toml::table& root, const char* key) {
  std::vector<std::pair<const toml::table*, const toml::node*>> out;
  const toml::node* n = root.get(key);
  if (!n) return out;
  const auto* arr = n->as_array();
  if (!arr) {
    c.error(n, fmt::format("'{}' must be an array of tables ([[{}]])", key, key));
    return std::nullopt;
  }
  for (const auto& e : *arr) {
    if (const auto* t = e.as_table())
      out.emplace_back(t, &e);
    else
      c.error(&e, fmt::format("each [[{}]] entry must be a table", key));
  }
  return out;
}

void parse_tables(Checker& c, const toml::table& root, Suite& s) {
  static const std::set<std::string> plain{"dataset", "method", "architecture", "representation",
                                           "split"};
  auto key_ok = [&](const std::string& k) {
    if (plain.count(k)) return true;
    for (const char* p : {"architecture_params.", "representation_params.", "method_params."})
      if (k.rfind(p, 0) == 0 && k.size() > std::string(p).size()) return true;
    return false;
  };
  const char* key_help =
      "dataset, method, architecture, representation, split, or architecture_params.NAME, "
      "representation_params.NAME, method_params.NAME";
  const auto tables = array_of_tables(c, root, "tables");
  if (!tables) return;
  for (const auto& entry : *tables) {
    const toml::table* t = entry.first;
    const toml::node* e = entry.second;
    c.keys(*t,
           {"title", "caption", "columns", "order", "labels", "rows", "row_order", "row_labels",
            "parts", "where"},
           "[[tables]]");
    nlohmann::json j;
    j["title"] = (*t)["title"].value_or(std::string("table"));
    if (auto cap = (*t)["caption"].value<std::string>()) j["caption"] = *cap;
    auto cols = (*t)["columns"].value<std::string>();
    if (!cols)
      c.error(e, fmt::format("[[tables]] needs 'columns' ({})", key_help));
    else if (!key_ok(*cols))
      c.error(t->get("columns"),
              fmt::format("unknown column key '{}' (keys: {})", *cols, key_help));
    else
      j["columns"] = *cols;
    if (auto r = (*t)["rows"].value<std::string>()) {
      if (!key_ok(*r))
        c.error(t->get("rows"), fmt::format("unknown row key '{}' (keys: {})", *r, key_help));
      else
        j["rows"] = *r;
    }
    for (const char* k : {"order", "labels", "row_order", "row_labels", "parts"}) {
      auto v = c.strings(t->get(k), k);
      if (!t->get(k)) continue;
      std::vector<std::string> list;
      for (const auto& [x, node] : v) list.push_back(x);
      j[k] = list;
    }
    for (const auto& [x, node] : c.strings(t->get("parts"), "parts"))
      if (x != "position" && x != "orientation")
        c.error(node, fmt::format("unknown part '{}' (parts: position, orientation)", x));
    auto same_size = [&](const char* a, const char* b) {
      if (j.contains(a) && j.contains(b) && j[a].size() != j[b].size())
        c.error(t->get(b),
                fmt::format("'{}' has {} entries but '{}' has {}", b, j[b].size(), a, j[a].size()));
      if (!j.contains(a) && j.contains(b))
        c.error(t->get(b), fmt::format("'{}' needs '{}' (the values it labels)", b, a));
    };
    same_size("order", "labels");
    same_size("row_order", "row_labels");
    if (const toml::node* w = t->get("where")) {
      auto wt = w->as_table();
      if (!wt)
        c.error(w, "'where' must be a table of key = value");
      else {
        nlohmann::json wj = nlohmann::json::object();
        for (const auto& [k, v] : *wt) {
          if (!key_ok(std::string(k.str())))
            c.error(&v, fmt::format("unknown key '{}' in 'where' (keys: {})", k.str(), key_help));
          if (auto sv = v.value<std::string>())
            wj[std::string(k.str())] = nlohmann::json::array({*sv});
          else if (v.as_array()) {
            nlohmann::json any = nlohmann::json::array();
            for (const auto& [x, xn] : c.strings(&v, "where")) any.push_back(x);
            wj[std::string(k.str())] = any;
          } else
            c.error(&v, "'where' values must be strings or arrays of strings (any of)");
        }
        j["where"] = wj;
      }
    }
    s.tables.push_back(j);
  }
  const auto claims = array_of_tables(c, root, "claims");
  if (!claims) return;
  for (const auto& [t, e] : *claims) {
    c.keys(*t, {"text", "better", "worse", "where", "metric", "paper", "source"}, "[[claims]]");
    nlohmann::json j;
    if (auto v = (*t)["text"].value<std::string>())
      j["text"] = *v;
    else
      c.error(e, "[[claims]] needs 'text' (the finding, in words)");
    for (const char* side : {"better", "worse", "where"}) {
      const toml::node* x = t->get(side);
      if (!x) {
        if (std::string(side) != "where")
          c.error(e, fmt::format("[[claims]] needs '{}' (a table of key = value naming the "
                                 "cells, e.g. {{ architecture = \"inception\" }})",
                                 side));
        continue;
      }
      auto xt = x->as_table();
      if (!xt) {
        c.error(x, fmt::format("'{}' must be a table of key = value", side));
        continue;
      }
      nlohmann::json m = nlohmann::json::object();
      for (const auto& [k, v] : *xt) {
        if (!key_ok(std::string(k.str())))
          c.error(&v, fmt::format("unknown key '{}' in '{}' (keys: {})", k.str(), side, key_help));
        if (auto sv = v.value<std::string>())
          m[std::string(k.str())] = *sv;
        else
          c.error(&v, fmt::format("'{}' values must be strings", side));
      }
      j[side] = m;
    }
    const std::string metric = (*t)["metric"].value_or(std::string("position.mae"));
    if (metric != "position.mae" && metric != "orientation.mae")
      c.error(t->get("metric"),
              fmt::format("unknown metric '{}' (claims compare per-volume errors: position.mae, "
                          "orientation.mae)",
                          metric));
    j["metric"] = metric;
    if (const toml::node* pn = t->get("paper")) {
      auto pa = pn->as_array();
      std::vector<double> v;
      if (pa)
        for (const auto& x : *pa)
          if (auto d = x.value<double>()) v.push_back(*d);
      if (!pa || pa->size() != 2 || v.size() != 2)
        c.error(pn, "'paper' must be the two published numbers [better, worse]");
      else
        j["paper"] = v;
    }
    if (auto v = (*t)["source"].value<std::string>()) j["source"] = *v;
    s.claims.push_back(j);
  }
  const auto references = array_of_tables(c, root, "references");
  if (!references) return;
  for (const auto& [t, e] : *references) {
    c.keys(*t,
           {"label", "source", "dataset", "representation", "split", "nmse", "position_mae_um",
            "orientation_mae_deg"},
           "[[references]]");
    nlohmann::json j;
    for (const char* k : {"label", "source", "dataset", "representation", "split"})
      if (auto v = (*t)[k].value<std::string>()) j[k] = *v;
    for (const char* k : {"nmse", "position_mae_um", "orientation_mae_deg"})
      if (const toml::node* x = t->get(k)) {
        if (auto v = x->value<double>())
          j[k] = *v;
        else
          c.error(x, fmt::format("'{}' must be a number", k));
      }
    if (!j.contains("label")) c.error(e, "[[references]] needs 'label'");
    s.references.push_back(j);
  }
}

}  // namespace

Suite load_suite(const std::string& path, const std::string& scale_name,
                 const std::map<std::string, std::string>& dataset_dirs) {
  toml::table root;
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    const auto& b = e.source().begin;
    throw InputError(fmt::format("{}:{}:{}: {}", path, b.line, b.column, e.description()));
  }
  Checker c{path, {}};
  Suite s;
  s.path = path;
  c.keys(root,
         {"name", "description", "seeds", "training", "datasets", "cells", "scales", "tables",
          "references", "claims"},
         "the suite");
  if (const toml::node* n = root.get("name")) {
    if (auto v = n->value<std::string>()) {
      s.name = *v;
      if (!is_identifier(s.name))
        c.error(n,
                fmt::format(
                    "suite name '{}' is not a plain name: it names the folder results/<name> ({})",
                    s.name, identifier_rule()));
    } else {
      c.error(n, "'name' must be a string");
    }
  } else {
    s.name = fs::path(path).stem().string();
    if (!is_identifier(s.name))
      c.errors.push_back(fmt::format("{}: the file name '{}' is not a plain name: set 'name' ({})",
                                     path, s.name, identifier_rule()));
  }
  s.description = root["description"].value_or(std::string());

  // scale
  Scale sc = builtin_scale(scale_name);
  if (scale_name != "paper" && scale_name != "lite" && scale_name != "smoke" &&
      !(root["scales"].as_table() && root["scales"].as_table()->contains(scale_name)))
    c.errors.push_back(fmt::format("{}: unknown scale '{}' (scales: paper, lite, smoke{})", path,
                                   scale_name,
                                   root["scales"].as_table() ? " and the suite's [scales]" : ""));
  if (auto st = root["scales"].as_table()) {
    for (const auto& [k, v] : *st) {
      auto t = v.as_table();
      if (!t) {
        c.error(&v, fmt::format("'scales.{}' must be a table", k.str()));
        continue;
      }
      c.keys(*t, {"count", "size", "epochs", "width"}, "a scale");
      const std::string scale_key(k.str());
      auto integer = [&](const char* key, int64_t lo, int64_t hi, std::optional<int64_t>& out) {
        const toml::node* x = t->get(key);
        if (!x) return;
        auto i = x->as_integer();
        if (!i || !(i->get() >= lo && i->get() <= hi)) {
          c.error(x, fmt::format("'scales.{}.{}' must be an integer in [{}, {}]", scale_key, key,
                                 lo, hi));
          return;
        }
        if (scale_key == scale_name) out = i->get();
      };
      integer("count", 1, int64_t{1} << 24, sc.count);
      integer("size", 1, 512, sc.size);
      integer("epochs", 1, 1000000, sc.epochs);
      if (const toml::node* x = t->get("width")) {
        std::optional<double> w;
        if (auto f = x->as_floating_point())
          w = f->get();
        else if (auto i = x->as_integer())
          w = static_cast<double>(i->get());
        if (!w || !(*w > 0 && *w <= 8))
          c.error(x, fmt::format("'scales.{}.width' must be a number in (0, 8]", k.str()));
        else if (k.str() == scale_name)
          sc.width = *w;
      }
    }
  }

  // datasets
  auto dt = root["datasets"].as_table();
  if (!dt) c.errors.push_back(fmt::format("{}: the suite needs a [datasets] table", path));
  std::map<std::string, int64_t> dataset_size;
  if (dt) {
    for (const auto& [k, v] : *dt) {
      SuiteDataset d;
      d.name = std::string(k.str());
      if (!is_identifier(d.name)) {
        c.errors.push_back(fmt::format(
            "{}:{}:{}: dataset key '{}' is not a plain name: it names files in the cache ({})",
            path, k.source().begin.line, k.source().begin.column, d.name, identifier_rule()));
        continue;
      }
      auto t = v.as_table();
      if (!t) {
        c.error(&v, fmt::format("'datasets.{}' must be a table", d.name));
        continue;
      }
      std::set<std::string> allowed{"file", "label_max"};
      for (const auto& n : dataset_sources().names()) allowed.insert(n);
      c.keys(*t, allowed, "a dataset");
      if (const toml::node* lm = t->get("label_max")) {
        auto arr = lm->as_array();
        if (arr && arr->size() == 6) {
          for (const auto& e : *arr) {
            auto v = e.value<double>();
            if (!v || *v <= 0) {
              c.error(&e, "'label_max' entries must be positive numbers");
              break;
            }
            d.label_max.push_back(*v);
          }
        } else {
          c.error(lm, "'label_max' must be 6 positive numbers (t_x, t_y, t_z, θ_x, θ_y, θ_z)");
        }
      }
      if (auto f = (*t)["file"].value<std::string>()) {
        d.file = *f;
        if (!fs::path(d.file).is_absolute())
          d.file = (fs::path(path).parent_path() / d.file).lexically_normal().string();
        std::error_code ec;
        if (!fs::exists(d.file, ec))
          c.error(t->get("file"), fmt::format("dataset file '{}' does not exist", d.file));
        else {
          try {
            dataset_size[d.name] = Dataset::open(d.file)->meta().shape[2];
          } catch (const InputError& e) {
            c.error(t->get("file"), e.what());
          }
        }
      } else {
        // a registered dataset source's table: [datasets.NAME.SOURCE]
        std::vector<std::pair<const DatasetSourceEntry*, const toml::node*>> given;
        for (const auto& [key, node] : *t)
          if (const DatasetSourceEntry* e = dataset_sources().find(std::string(key.str())))
            given.emplace_back(e, &node);
        if (given.size() != 1) {
          c.error(&v, fmt::format("dataset '{}' needs 'file' or one dataset source table ({}){}",
                                  d.name, dataset_sources().registered_list(),
                                  given.empty() ? "" : ", not several"));
        } else if (const toml::table* st = given[0].second->as_table(); !st) {
          c.error(given[0].second,
                  fmt::format("'datasets.{}.{}' must be a table", d.name, given[0].first->name));
        } else {
          const DatasetSourceEntry& src = *given[0].first;
          std::set<std::string> keys;
          for (const auto& p : src.params) keys.insert(p.name);
          c.keys(*st, keys, src.what.c_str());
          DatasetSourceContext ctx;
          ctx.dataset = d.name;
          ctx.suite_dir = fs::path(path).parent_path().string();
          ctx.scale = scale_name;
          ctx.scale_count = sc.count;
          ctx.scale_size = sc.size;
          if (dataset_dirs.count(d.name)) ctx.dir = dataset_dirs.at(d.name);
          std::vector<ParamIssue> issues;
          int64_t volume_size = 0;
          d.source = src.name;
          d.settings = src.resolve(toml_to_json(*st), ctx, volume_size, issues);
          for (const auto& is : issues) {
            const toml::node* at = is.key.empty() ? nullptr : st->get(is.key);
            c.error(at ? at : st, is.message);
          }
          // The declared ranges and choices hold for every source: checked here
          // for each key the source itself did not already find fault with.
          std::set<std::string> faulted;
          for (const auto& is : issues) faulted.insert(is.key);
          for (const auto& p : src.params) {
            const toml::node* v = st->get(p.name);
            if (!v || faulted.count(p.name)) continue;
            const auto x = v->value<double>();
            if ((p.type == ParamType::Int || p.type == ParamType::Real) && x &&
                ((p.min && *x < *p.min) || (p.max && *x > *p.max)))
              c.error(v, fmt::format("'{}' = {} is outside [{}, {}] ({})", p.name, *x,
                                     p.min ? fmt::format("{}", *p.min) : "-inf",
                                     p.max ? fmt::format("{}", *p.max) : "inf", p.help));
            if (p.type == ParamType::Choice)
              if (auto sv = v->value<std::string>();
                  sv && std::find(p.choices.begin(), p.choices.end(), *sv) == p.choices.end())
                c.error(v, fmt::format("'{}' = '{}' is not one of: {}", p.name, *sv,
                                       fmt::join(p.choices, ", ")));
          }
          dataset_size[d.name] = volume_size;
        }
      }
      s.datasets[d.name] = d;
    }
  }

  // defaults
  TrainOptions defaults;
  apply_training(c, root.get("training"), defaults);
  std::vector<int64_t> seeds{1};
  if (auto a = root["seeds"].as_array()) {
    seeds.clear();
    for (const auto& e : *a) {
      if (auto i = e.value<int64_t>())
        seeds.push_back(*i);
      else
        c.error(&e, "'seeds' entries must be integers");
    }
  }

  // cells
  auto cells = root["cells"].as_array();
  if (!cells)
    c.errors.push_back(fmt::format("{}: the suite needs at least one [[cells]] table", path));
  std::set<std::string> names;
  if (cells) {
    for (const auto& node : *cells) {
      auto t = node.as_table();
      if (!t) {
        c.error(&node, "each [[cells]] entry must be a table");
        continue;
      }
      c.keys(*t,
             {"dataset", "method", "method_params", "architecture", "representation", "split",
              "seeds", "architecture_params", "representation_params", "training"},
             "[[cells]]");
      const std::string method = (*t)["method"].value_or(std::string("cnn"));
      if (method != "cnn") {
        add_method_cells(c, s, *t, node, method, seeds, names);
        continue;
      }
      TrainOptions train = defaults;
      apply_training(c, t->get("training"), train);
      if (sc.epochs) train.max_epochs = *sc.epochs;
      std::vector<int64_t> cell_seeds = seeds;
      if (auto a = (*t)["seeds"].as_array()) {
        cell_seeds.clear();
        for (const auto& e : *a)
          if (auto i = e.value<int64_t>()) cell_seeds.push_back(*i);
      }
      std::map<std::string, const toml::node*> awhere, rwhere;
      auto aparams = param_table(c, t->get("architecture_params"), "architecture_params", awhere);
      auto rparams =
          param_table(c, t->get("representation_params"), "representation_params", rwhere);
      auto dsets = c.strings(t->get("dataset"), "dataset");
      if (dsets.empty()) c.error(&node, "[[cells]] needs 'dataset'");
      auto archs = c.strings(t->get("architecture"), "architecture");
      if (archs.empty()) archs.emplace_back("inception", &node);
      auto reprs = c.strings(t->get("representation"), "representation");
      if (reprs.empty()) reprs.emplace_back("vol", &node);
      auto splits = c.strings(t->get("split"), "split");
      if (splits.empty()) splits.emplace_back("3d", &node);
      for (const auto& [sp, sn] : splits)
        if (sp != "6d" && sp != "3d" && sp != "1d")
          c.error(sn, fmt::format("unknown label split '{}' (splits: 6d, 3d, 1d)", sp));
      for (const auto& [dn, dnode] : dsets) {
        if (!known_dataset(c, s, dn, dnode)) continue;
        for (const auto& [an, anode] : archs) {
          const auto* ae = architectures().find(an);
          if (!ae) {
            c.error(anode, architectures().unknown_message(an));
            continue;
          }
          auto ap = aparams;
          if (sc.width && !ap.count("width")) ap["width"] = *sc.width;
          std::vector<ParamIssue> issues;
          resolve_params(ae->params, ap, issues);
          for (const auto& i : issues)
            c.error(awhere.count(i.key) ? awhere[i.key] : anode,
                    "architecture '" + an + "': " + i.message);
          for (const auto& [rn, rnode] : reprs) {
            const auto* re = representations().find(rn);
            if (!re) {
              c.error(rnode, representations().unknown_message(rn));
              continue;
            }
            if (!ae->accepts(re->layout)) {
              c.error(rnode, fmt::format(
                                 "architecture '{}' does not accept representation '{}' ({} input)",
                                 an, rn, to_string(re->layout)));
              continue;
            }
            auto rp = rparams;
            bool has_size = false;
            for (const auto& p : re->params) has_size |= p.name == "size";
            if (has_size && !rp.count("size") && dataset_size.count(dn))
              rp["size"] = dataset_size[dn];
            std::vector<ParamIssue> ri;
            resolve_params(re->params, rp, ri);
            for (const auto& i : ri)
              c.error(rwhere.count(i.key) ? rwhere[i.key] : rnode,
                      "representation '" + rn + "': " + i.message);
            for (const auto& [sp, sn] : splits) {
              for (auto seed : cell_seeds) {
                SuiteCell cell;
                cell.dataset = dn;
                std::string extra;
                for (const auto& [k, v] : aparams)
                  if (k != "width") extra += (extra.empty() ? "" : ",") + k + "=" + format_value(v);
                cell.name =
                    sanitize(fmt::format("{}-{}{}-{}-{}-s{}", dn, an,
                                         extra.empty() ? "" : "[" + extra + "]", rn, sp, seed));
                auto kv = [](const std::map<std::string, ParamValue>& m) {
                  std::string out;
                  for (const auto& [k, v] : m)
                    out += (out.empty() ? "" : ",") + k + "=" + format_value(v);
                  return out;
                };
                cell.method_params = {{"architecture", an},
                                      {"representation", rn},
                                      {"split", sp},
                                      {"architecture_params", kv(ap)},
                                      {"representation_params", kv(rp)}};
                cell.train = train;
                cell.train.seed = static_cast<uint64_t>(seed);
                nlohmann::json key{{"dataset", dn},        {"method", "cnn"},
                                   {"architecture", an},   {"architecture_params", kv(ap)},
                                   {"representation", rn}, {"representation_params", kv(rp)},
                                   {"split", sp}};
                nlohmann::json tj = train.to_json();
                tj.erase("seed");
                key["training"] = tj;
                cell.key = key;
                if (!names.insert(cell.name).second)
                  c.error(&node, fmt::format("cell '{}' is defined twice", cell.name));
                else
                  s.cells.push_back(cell);
              }
            }
          }
        }
      }
    }
  }
  parse_tables(c, root, s);
  if (!c.errors.empty()) {
    std::string msg =
        fmt::format("{} problem{} in suite:", c.errors.size(), c.errors.size() == 1 ? "" : "s");
    for (const auto& e : c.errors) msg += "\n  " + e;
    throw InputError(msg);
  }
  return s;
}

std::string materialize_dataset(const SuiteDataset& d, const std::string& cache_dir) {
  if (!d.file.empty()) return d.file;
  const DatasetSourceEntry& src = dataset_sources().at(d.source);
  // the dataset schema is part of the key: a new schema, new cache entries
  std::string text = fmt::format("schema{}", kDatasetSchemaVersion) + d.settings.dump();
  if (src.cache_key_extra) text += src.cache_key_extra(d.settings);
  const uint64_t h = stable_hash(text);
  fs::create_directories(cache_dir);
  const std::string path =
      join_inside(cache_dir, fmt::format("{}-{:012x}.h5", d.name, h & 0xFFFFFFFFFFFFull),
                  "dataset key")
          .string();
  if (fs::exists(path)) return path;
  // The tasks of a SLURM array may want the same dataset at once: one writes
  // it, the others wait for it.
  const std::string lock = path + ".lock";
  const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0)
    throw InputError(
        fmt::format("dataset cache: cannot open '{}': {}", lock, std::strerror(errno)));
  struct Unlock {
    int fd;
    ~Unlock() { ::close(fd); }
  } unlock{fd};
  if (::flock(fd, LOCK_EX) != 0)
    throw InputError(
        fmt::format("dataset cache: cannot lock '{}': {}", lock, std::strerror(errno)));
  if (fs::exists(path)) return path;
  src.write(d.name, d.settings, path);
  return path;
}

}  // namespace octb
