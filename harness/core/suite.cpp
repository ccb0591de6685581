#include "octbench/suite.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <sys/file.h>
#include <toml++/toml.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <optional>
#include <set>
#include <sstream>

#include "octbench/architecture.h"
#include "octbench/atomic_file.h"
#include "octbench/dataset.h"
#include "octbench/dataset_source.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/metric.h"
#include "octbench/plugin_loader.h"
#include "octbench/representation.h"
#include "octbench/results.h"
#include "octbench/safe_path.h"
#include "octbench/stable_hash.h"
#include "octbench/training_settings.h"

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
  // The same problem found for several cells of one [[cells]] table is reported once.
  void error(const toml::node* n, const std::string& msg) {
    std::string e = at(n) + ": " + msg;
    if (std::find(errors.begin(), errors.end(), e) == errors.end()) errors.push_back(std::move(e));
  }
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

void apply_training(Checker& c, const toml::node* n, TrainOptions& o) {
  if (!n) return;
  auto t = n->as_table();
  if (!t) {
    c.error(n, "'training' must be a table");
    return;
  }
  std::set<std::string> keys{"variant"};
  for (const auto& s : training_settings())
    if (s.settable) keys.insert(s.spec.name);
  c.keys(*t, keys, "training");
  if (auto v = (*t)["variant"].value<std::string>()) {  // a preset under the other keys
    try {
      o.variant(*v);
    } catch (const InputError& e) {
      c.error(t->get("variant"), e.what());
    }
  }
  for (const auto& s : training_settings()) {
    const toml::node* x = s.settable ? t->get(s.spec.name) : nullptr;
    if (!x) continue;
    const std::string where = fmt::format("'training.{}'", s.spec.name);
    const auto v = to_param(*x);
    if (!v) {
      c.error(x, fmt::format("{} must be a {}", where, to_string(s.spec.type)));
      continue;
    }
    const std::string problem = check_training_value(s, *v, where);
    if (!problem.empty())
      c.error(x, problem);
    else
      s.set(o, *v);
  }
}

struct Scale {
  std::optional<int64_t> count, size, epochs;
  std::optional<double> width;
  const toml::node* training = nullptr;  // [scales.X.training]: over every cell's training
  std::optional<std::vector<int64_t>> seeds;
  // A built-in scale's own training settings: the base under the suite's
  // [training], each cell's and [scales.X.training], which can undo any of them.
  void (*preset)(TrainOptions&) = nullptr;
};

// lite's schedule, chosen by measurement with its count, epochs and width
// (docs/training.md, "The lite preset"): a linear warm-up over one epoch, then
// cosine decay from lr 3e-3 to 3e-5, with EMA weights.
void lite_training(TrainOptions& o) {
  o.schedule = "cosine";
  o.lr = 3e-3;
  o.warmup_epochs = 1;
  o.final_lr_factor = 0.01;
  o.ema = true;
}

Scale builtin_scale(const std::string& s) {
  Scale sc;
  if (s == "smoke") sc.count = 60, sc.size = 32, sc.epochs = 2, sc.width = 0.25;
  if (s == "lite") {
    sc.count = 2000, sc.size = 32, sc.epochs = 18, sc.width = 0.25;
    sc.preset = lite_training;
  }
  return sc;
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

// A TOML value as a parameter value: a scalar, or a component written as a
// table { name = "inception", link = "concat" } (nested components alike).
// `where` gets the node of every parameter path, for messages.
std::optional<ParamValue> toml_param(Checker& c, const toml::node& n, const std::string& path,
                                     std::map<std::string, const toml::node*>& where) {
  if (auto p = to_param(n)) {
    where[path] = &n;
    return p;
  }
  if (const auto* t = n.as_table()) {
    auto name = (*t)["name"].value<std::string>();
    if (!name) {
      c.error(&n,
              fmt::format("'{}' is a table: it needs 'name' (a registered component) and "
                          "then its parameters, e.g. {{ name = \"inception\", link = \"concat\" }}",
                          path));
      return std::nullopt;
    }
    where[path] = t->get("name");
    std::map<std::string, ParamValue> sub;
    for (const auto& [k, v] : *t) {
      if (k.str() == "name") continue;
      if (auto x = toml_param(c, v, path + "." + std::string(k.str()), where))
        sub[std::string(k.str())] = *x;
    }
    return component(*name, std::move(sub));
  }
  c.error(&n, fmt::format("'{}' must be a number, string, boolean or a component table "
                          "{{ name = ..., ... }}",
                          path));
  return std::nullopt;
}

// One value a [[cells]] table gives a method parameter (an array gives several:
// one cell each), with the nodes of its parts.
struct ParamChoice {
  ParamValue value;
  std::map<std::string, const toml::node*> where;
};

// The choices of every parameter the cell table gives, in declaration order.
// A component parameter P also takes P_params = { ... }: parameters for each
// of its choices (a choice's own table wins).
std::vector<std::pair<std::string, std::vector<ParamChoice>>> cell_choices(Checker& c,
                                                                           const toml::table& t,
                                                                           const MethodEntry& m) {
  std::vector<std::pair<std::string, std::vector<ParamChoice>>> out;
  for (const auto& spec : m.params) {
    std::vector<ParamChoice> choices;
    if (const toml::node* n = t.get(spec.name)) {
      auto add = [&](const toml::node& x) {
        ParamChoice ch;
        if (auto v = toml_param(c, x, spec.name, ch.where)) {
          ch.value = *v;
          choices.push_back(std::move(ch));
        }
      };
      if (const auto* arr = n->as_array()) {
        for (const auto& x : *arr) add(x);
        if (arr->empty()) c.error(n, fmt::format("'{}' is an empty array", spec.name));
      } else {
        add(*n);
      }
    }
    if (spec.type == ParamType::Component) {
      const std::string list = spec.name + "_params";
      if (const toml::node* n = t.get(list)) {
        std::map<std::string, ParamValue> sub;
        std::map<std::string, const toml::node*> where;
        if (const auto* pt = n->as_table()) {
          for (const auto& [k, v] : *pt)
            if (auto x = toml_param(c, v, spec.name + "." + std::string(k.str()), where))
              sub[std::string(k.str())] = *x;
        } else {
          c.error(n, fmt::format("'{}' must be a table", list));
        }
        if (choices.empty())
          choices.push_back({ParamValue(std::get<std::string>(spec.default_value)), {}});
        for (auto& ch : choices) {
          std::string name;
          std::map<std::string, ParamValue> own;
          if (auto str = std::get_if<std::string>(&ch.value))
            name = *str;
          else if (const ComponentValue* cv = as_component(ch.value)) {
            name = cv->name;
            own = cv->params;
          } else
            continue;  // resolve_params reports it
          for (const auto& [k, v] : sub)
            if (!own.count(k)) {
              own[k] = v;
              ch.where[spec.name + "." + k] = where[spec.name + "." + k];
            }
          ch.value = component(name, std::move(own));
        }
      }
    }
    if (!choices.empty()) out.emplace_back(spec.name, std::move(choices));
  }
  return out;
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
  // dataset, method, a column of some method (architecture, representation,
  // split), a parameter of some method, or a path into a component parameter
  // (architecture.link); the schema-1 spellings architecture_params.NAME,
  // representation_params.NAME and method_params.NAME name the same values.
  std::set<std::string> plain{"dataset", "method", "architecture", "representation", "split"};
  std::set<std::string> components;
  for (const MethodEntry* m : methods().entries())
    for (const auto& p : m->params) {
      plain.insert(p.name);
      if (p.type == ParamType::Component) components.insert(p.name);
    }
  auto key_ok = [&](const std::string& k) {
    if (plain.count(k)) return true;
    const auto dot = k.find('.');
    if (dot == std::string::npos || dot + 1 >= k.size()) return false;
    const std::string head = k.substr(0, dot);
    if (head == "method_params") return true;
    if (components.count(head)) return true;
    const std::string suffix = "_params";
    return head.size() > suffix.size() &&
           head.compare(head.size() - suffix.size(), suffix.size(), suffix) == 0 &&
           components.count(head.substr(0, head.size() - suffix.size()));
  };
  std::string key_help =
      "dataset, method, architecture, representation, split, a method "
      "parameter, or COMPONENT.NAME (";
  for (const auto& x : components) key_help += x + ".NAME, ";
  key_help += "e.g. architecture.link)";
  // metrics = [...]: the tables' metric columns (registered metrics), for
  // every table or, inside a [[tables]] entry, for that one
  auto metric_list = [&](const toml::node* n) {
    std::vector<std::string> out;
    for (const auto& [x, node] : c.strings(n, "metrics")) {
      if (!metrics().find(x))
        c.error(node, metrics().unknown_message(x));
      else
        out.push_back(x);
    }
    return out;
  };
  if (const toml::node* m = root.get("metrics")) s.table_metrics = metric_list(m);
  const auto tables = array_of_tables(c, root, "tables");
  if (!tables) return;
  for (const auto& entry : *tables) {
    const toml::table* t = entry.first;
    const toml::node* e = entry.second;
    c.keys(*t,
           {"title", "caption", "columns", "order", "labels", "rows", "row_order", "row_labels",
            "parts", "where", "metrics"},
           "[[tables]]");
    nlohmann::json j;
    if (const toml::node* m = t->get("metrics")) j["metrics"] = metric_list(m);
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
        if (auto sv = v.value<std::string>()) {
          std::string value = *sv;
          // a file parameter ("architecture.file") names its file as the cells do: a
          // relative path against the suite file's folder
          const std::string key(k.str());
          if (key.rfind("architecture.", 0) == 0 && !value.empty() && fs::path(value).is_relative())
            for (const auto& an : architectures().names())
              for (const auto& spec : architectures().at(an).params)
                if (spec.is_file && "architecture." + spec.name == key)
                  value = (fs::absolute(fs::path(c.path).parent_path()) / value)
                              .lexically_normal()
                              .string();
          m[key] = value;
        } else {
          c.error(&v, fmt::format("'{}' values must be strings", side));
        }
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
    const std::vector<std::string> texts{"label", "source", "dataset", "representation", "split"};
    std::vector<std::string> numbers{"nmse", "position_mae_um", "orientation_mae_deg"};
    for (const auto& f : kUncertaintyFigures) numbers.push_back(f.key);
    std::set<std::string> known(texts.begin(), texts.end());
    known.insert(numbers.begin(), numbers.end());
    c.keys(*t, known, "[[references]]");
    nlohmann::json j;
    for (const auto& k : texts)
      if (auto v = (*t)[k].value<std::string>()) j[k] = *v;
    for (const auto& k : numbers)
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

std::optional<std::vector<int64_t>> seeds_from_environment() {
  const char* e = std::getenv("OCTBENCH_SEEDS");
  if (!e || !*e) return std::nullopt;
  std::vector<int64_t> out;
  std::stringstream in(e);
  for (std::string item; std::getline(in, item, ',');) {
    char* end = nullptr;
    const long long v = std::strtoll(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || v < 0)
      throw InputError(fmt::format(
          "OCTBENCH_SEEDS='{}': '{}' is not a seed (a comma-separated list of integers >= 0, "
          "e.g. 4,5,6)",
          e, item));
    out.push_back(v);
  }
  return out;
}

namespace {

// plugins = ["FILE.so", ...]: plugin files (relative to the suite's folder)
// loaded before the cells name what they register. A plugin of the same file
// name already loaded (--plugin, OCTBENCH_PLUGIN_PATH) is not loaded again.
void load_suite_plugins(Checker& c, const toml::table& root, const std::string& path) {
  const toml::node* pn = root.get("plugins");
  if (!pn) return;
  const auto* a = pn->as_array();
  if (!a) {
    c.error(pn, "'plugins' must be a list of plugin files (.so), relative to the suite's folder");
    return;
  }
  for (const auto& e : *a) {
    const auto v = e.value<std::string>();
    if (!v || v->empty()) {
      c.error(&e, "'plugins' entries must be plugin file names (.so)");
      continue;
    }
    const fs::path file =
        fs::path(*v).is_absolute() ? fs::path(*v) : fs::path(path).parent_path() / *v;
    bool loaded = false;
    for (const auto& l : loaded_plugins())
      loaded = loaded || fs::path(l.path).filename() == file.filename();
    if (loaded) continue;
    try {
      load_plugin(file.string());
    } catch (const InputError& ex) {
      c.error(&e, fmt::format("plugin '{}': {} (the example plugins are built by `make "
                              "example-plugins`; or give the file with --plugin)",
                              *v, ex.what()));
    }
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
          "references", "claims", "metrics", "plugins"},
         "the suite");
  load_suite_plugins(c, root, path);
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
      c.keys(*t, {"count", "size", "epochs", "width", "training", "seeds"}, "a scale");
      const std::string scale_key(k.str());
      if (const toml::node* tr = t->get("training")) {
        TrainOptions check;  // every scale's table is validated, not only the chosen one's
        const size_t before = c.errors.size();
        apply_training(c, tr, check);
        if (scale_key == scale_name && c.errors.size() == before) sc.training = tr;
      }
      if (const toml::node* sn = t->get("seeds")) {
        std::vector<int64_t> v;
        const auto* a = sn->as_array();
        if (!a || a->empty())
          c.error(sn, fmt::format("'scales.{}.seeds' must be a list of integers", scale_key));
        if (a)
          for (const auto& e : *a) {
            if (auto i = e.value<int64_t>())
              v.push_back(*i);
            else
              c.error(&e, fmt::format("'scales.{}.seeds' entries must be integers", scale_key));
          }
        if (scale_key == scale_name && a && !a->empty()) sc.seeds = v;
      }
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
      std::set<std::string> allowed{"label_max"};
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
      // file = "x.h5" is short for file = { path = "x.h5" }
      toml::table file_table;
      const toml::node* shorthand = nullptr;
      if (const toml::node* f = t->get("file"); f && f->as_string()) {
        file_table.insert("path", *f->as_string());
        shorthand = f;
      }
      {
        // a registered dataset source's table: [datasets.NAME.SOURCE]
        std::vector<std::pair<const DatasetSourceEntry*, const toml::node*>> given;
        for (const auto& [key, node] : *t)
          if (const DatasetSourceEntry* e = dataset_sources().find(std::string(key.str())))
            given.emplace_back(e, node.as_string() && key.str() == "file"
                                      ? static_cast<const toml::node*>(&file_table)
                                      : &node);
        if (given.size() != 1) {
          c.error(&v, fmt::format("dataset '{}' needs one dataset source ({}){}", d.name,
                                  dataset_sources().registered_list(),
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
            c.error(shorthand ? shorthand : at ? at : st, is.message);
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
          if (src.existing && issues.empty()) d.file = src.existing(d.settings);
        }
      }
      s.datasets[d.name] = d;
    }
  }

  // defaults
  TrainOptions defaults;
  if (sc.preset) sc.preset(defaults);  // under the suite's own [training] and each cell's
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
  if (sc.seeds) seeds = *sc.seeds;
  // $OCTBENCH_SEEDS (set by `run --seeds` and `nightly`, inherited by a run's cell processes)
  // replaces every seed list of the suite
  const auto env_seeds = seeds_from_environment();
  if (env_seeds) seeds = *env_seeds;

  // cells: dataset × every combination of the method parameters given as
  // arrays × seeds, for any registered method (a cell without 'method' is a cnn)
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
      const std::string method = (*t)["method"].value_or(default_method_name());
      const MethodEntry* me = methods().find(method);
      if (!me) {
        c.error(t->get("method") ? t->get("method") : &node, methods().unknown_message(method));
        continue;
      }
      // keys: the cell's own, the method's parameters (and P_params for a component P)
      std::set<std::string> allowed{"dataset", "method", "method_params", "seeds"};
      if (me->seeded) allowed.insert("training");
      if (me->seeded) allowed.insert("ensemble");
      std::vector<std::string> own;
      for (const auto& p : me->params) {
        allowed.insert(p.name);
        own.push_back(p.name);
        if (p.type == ParamType::Component) allowed.insert(p.name + "_params");
      }
      for (const auto& [k, v] : *t) {
        const std::string key(k.str());
        if (allowed.count(key)) continue;
        bool elsewhere = key == "training";
        for (const MethodEntry* other : methods().entries())
          for (const auto& p : other->params)
            elsewhere |=
                p.name == key || (p.type == ParamType::Component && p.name + "_params" == key);
        if (elsewhere)
          c.error(&v,
                  fmt::format("'{}' does not apply to method '{}' ({})", key, method,
                              key == "training"
                                  ? "its result does not depend on training settings"
                                  : "its parameters: " +
                                        (own.empty() ? std::string("none")
                                                     : fmt::format("{}", fmt::join(own, ", ")))));
        else
          c.errors.push_back(fmt::format("{}:{}:{}: unknown key '{}' in [[cells]] (allowed: {})",
                                         path, k.source().begin.line, k.source().begin.column, key,
                                         fmt::join(allowed, ", ")));
      }
      TrainOptions train = defaults;
      if (me->seeded) {
        apply_training(c, t->get("training"), train);
        if (sc.epochs) train.max_epochs = *sc.epochs;
        if (sc.training) apply_training(c, sc.training, train);
      }
      std::vector<int64_t> cell_seeds = seeds;
      if (auto a = (*t)["seeds"].as_array()) {
        cell_seeds.clear();
        for (const auto& e : *a)
          if (auto i = e.value<int64_t>()) cell_seeds.push_back(*i);
      }
      if (env_seeds) cell_seeds = *env_seeds;
      if (!me->seeded) cell_seeds = {cell_seeds.empty() ? 1 : cell_seeds.front()};
      // ensemble = true: one more cell per configuration, its seeds as one deep ensemble
      bool ensemble = false;
      if (const toml::node* en = t->get("ensemble")) {
        if (auto b = en->value<bool>())
          ensemble = *b;
        else
          c.error(en, "'ensemble' must be true or false");
        if (ensemble && cell_seeds.size() < 2)
          c.error(en, fmt::format("'ensemble = true' needs at least two seeds (the cells have {})",
                                  cell_seeds.size()));
      }
      // method_params = { ... }: parameters as one table (any method)
      std::map<std::string, const toml::node*> mwhere;
      std::map<std::string, ParamValue> mparams;
      if (const toml::node* mpn = t->get("method_params")) {
        if (const auto* mt = mpn->as_table()) {
          for (const auto& [k, v] : *mt)
            if (auto x = toml_param(c, v, std::string(k.str()), mwhere))
              mparams[std::string(k.str())] = *x;
        } else {
          c.error(mpn, "'method_params' must be a table");
        }
      }
      const auto choices = cell_choices(c, *t, *me);
      auto dsets = c.strings(t->get("dataset"), "dataset");
      if (dsets.empty()) c.error(&node, "[[cells]] needs 'dataset'");
      for (const auto& [dn, dnode] : dsets) {
        if (!known_dataset(c, s, dn, dnode)) continue;
        std::vector<size_t> at(choices.size(), 0);
        for (bool more = true; more;) {
          std::map<std::string, ParamValue> given = mparams;
          std::map<std::string, const toml::node*> where = mwhere;
          for (size_t i = 0; i < choices.size(); ++i) {
            const ParamChoice& ch = choices[i].second[at[i]];
            given[choices[i].first] = ch.value;
            for (const auto& [k, n] : ch.where) where[k] = n;
          }
          // next combination (the last parameter varies fastest)
          more = false;
          for (size_t i = choices.size(); i-- > 0;) {
            if (++at[i] < choices[i].second.size()) {
              more = true;
              break;
            }
            at[i] = 0;
          }
          std::optional<int64_t> lateral;
          if (dataset_size.count(dn)) lateral = dataset_size[dn];
          // a file parameter's relative path is taken against the suite file's folder
          const auto full = absolute_file_params(
              me->params, with_context_defaults(me->params, given, lateral, sc.width),
              fs::path(path).parent_path().string());
          std::vector<ParamIssue> issues;
          const Params resolved = resolve_params(me->params, full, issues);
          if (issues.empty() && me->check) issues = me->check(resolved);
          if (issues.empty()) try {
              file_param_hashes(me->params, resolved);  // every file it names is readable
            } catch (const InputError& e) {
              const std::string m = e.what();
              issues.push_back({m.substr(0, m.find(':')), m});
            }
          for (const auto& i : issues) {
            const toml::node* n = nullptr;
            for (std::string k = i.key; !n && !k.empty();) {
              if (where.count(k)) n = where[k];
              const auto dot = k.rfind('.');
              k = dot == std::string::npos ? std::string() : k.substr(0, dot);
            }
            bool component_issue = i.key.find('.') != std::string::npos;
            for (const auto& p : me->params)
              component_issue |= p.name == i.key && p.type == ParamType::Component;
            c.error(n ? n : &node,
                    component_issue ? i.message : "method '" + method + "': " + i.message);
          }
          if (!issues.empty()) continue;
          nlohmann::json key{{"dataset", dn}, {"method", method}};
          for (const auto& [k, v] : method_columns(*me, resolved)) key[k] = v;
          key["params"] = configuration_json(me->params, resolved);
          if (me->seeded) {
            nlohmann::json tj = train.to_json();
            tj.erase("seed");
            key["training"] = tj;
          }
          const std::string label = method_cell_label(*me, resolved, given);
          for (auto seed : cell_seeds) {
            SuiteCell cell;
            cell.dataset = dn;
            cell.method = method;
            cell.method_params = full;
            cell.train = train;
            cell.train.seed = static_cast<uint64_t>(seed);
            cell.name = sanitize(fmt::format("{}-{}-s{}", dn, label, seed));
            cell.key = key;
            if (!names.insert(cell.name).second)
              c.error(&node, fmt::format("cell '{}' is defined twice", cell.name));
            else
              s.cells.push_back(cell);
          }
          if (ensemble && cell_seeds.size() >= 2) {
            SuiteCell cell;
            cell.dataset = dn;
            cell.method = method;
            cell.method_params = full;
            cell.train = train;
            cell.train.seed = static_cast<uint64_t>(cell_seeds.front());
            cell.name = sanitize(fmt::format("{}-{}-ensemble", dn, label));
            cell.key = key;
            cell.key["ensemble"] = cell_seeds;
            for (size_t k = s.cells.size() - cell_seeds.size(); k < s.cells.size(); ++k)
              cell.ensemble_of.push_back(s.cells[k].name);
            if (!names.insert(cell.name).second)
              c.error(&node, fmt::format("cell '{}' is defined twice", cell.name));
            else
              s.cells.push_back(cell);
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
  const DatasetSourceEntry& src = dataset_sources().at(d.source);
  if (src.existing) return src.existing(d.settings);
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
  // Partial files of this dataset are left only by a writer that was killed
  // (SIGKILL, a lost node): while this process holds the lock no one else writes it.
  remove_partial_files(path);
  src.write(d.name, d.settings, path);
  return path;
}

}  // namespace octb
