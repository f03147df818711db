//! The documentation against the code: every key the scene parser accepts is documented in
//! `docs/scene-format.md` (and every key documented there is accepted), every built-in scene
//! is listed where the docs list them, and the README's scene parses.
//!
//! The keys come from the parser itself, not from a copy: a scene with an unknown key
//! `__probe__` in a table is rejected with the list of keys allowed there (serde's field list
//! of that table's struct, `deny_unknown_fields`), and each allowed key is probed in turn to
//! tell the tables from the values. A key added to the scene format therefore fails this test
//! until it is documented.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use thaw::scene::{BUILTIN_SCENES, parse_scene_str};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
const PROBE: &str = "__probe__";

fn read_doc(relative: &str) -> String {
    let path = Path::new(ROOT).join(relative);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

/// How a table is written in a scene: `[name]` or, an array of tables, `[[name]]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Table,
    Array,
}

/// One table the parser accepts: its dotted path (`""` for the top level, `simulation`,
/// `object`, `materials.ice`), how it is written, and its keys.
#[derive(Debug)]
struct TableKeys {
    path: String,
    kind: Kind,
    /// Keys holding values (numbers, strings, arrays of numbers).
    values: Vec<String>,
    /// Keys holding tables, by their path.
    tables: Vec<String>,
}

/// A scene with `format = 1` and a probe key inside the tables along `path`.
fn probe_scene(path: &[(String, Kind)]) -> String {
    let mut inner = toml::Table::new();
    inner.insert(PROBE.into(), toml::Value::Integer(1));
    let mut value = toml::Value::Table(inner);
    for (key, kind) in path.iter().rev() {
        if *kind == Kind::Array {
            value = toml::Value::Array(vec![value]);
        }
        let mut t = toml::Table::new();
        t.insert(key.clone(), value);
        value = toml::Value::Table(t);
    }
    let mut top = match value {
        toml::Value::Table(t) => t,
        other => panic!("the probe scene is a table, not {other:?}"),
    };
    // A probe of the top-level key `format` itself replaces it (and is rejected as a
    // version error, so it counts as a value).
    top.entry("format").or_insert(toml::Value::Integer(1));
    toml::to_string(&top).unwrap_or_else(|e| panic!("serialise the probe scene: {e}"))
}

/// The keys the parser allows in the table at `path`, or `None` when no table is accepted
/// there (the key holds a value, or a table of another kind).
fn allowed_keys(path: &[(String, Kind)]) -> Option<Vec<String>> {
    let source = probe_scene(path);
    let message = match parse_scene_str(&source, "probe.toml", Path::new(".")) {
        Ok(_) => panic!("a scene with the key {PROBE} was accepted:\n{source}"),
        Err(e) => e.to_string(),
    };
    let unknown = format!("unknown key `{PROBE}`");
    let at = message.find(&unknown)?;
    let rest = &message[at + unknown.len()..];
    let Some(list) = rest.strip_prefix("; the keys allowed here are ") else {
        return Some(Vec::new()); // a table without keys
    };
    let list = list.lines().next().unwrap_or_default();
    Some(
        list.split(", ")
            .map(|k| k.trim().trim_matches('`').to_string())
            .filter(|k| !k.is_empty())
            .collect(),
    )
}

/// Every table of the scene format, found from the top level down.
fn scene_tables() -> Vec<TableKeys> {
    fn walk(path: Vec<(String, Kind)>, kind: Kind, out: &mut Vec<TableKeys>) {
        let keys = allowed_keys(&path).unwrap_or_else(|| {
            panic!(
                "the table {} was not probed as a table",
                dotted(&path).as_str()
            )
        });
        let mut entry = TableKeys {
            path: dotted(&path),
            kind,
            values: Vec::new(),
            tables: Vec::new(),
        };
        let mut children = Vec::new();
        for key in keys {
            let mut found = None;
            for k in [Kind::Table, Kind::Array] {
                let mut child = path.clone();
                child.push((key.clone(), k));
                if allowed_keys(&child).is_some() {
                    found = Some((child, k));
                    break;
                }
            }
            match found {
                Some((child, k)) => {
                    entry.tables.push(dotted(&child));
                    children.push((child, k));
                }
                None => entry.values.push(key),
            }
        }
        out.push(entry);
        for (child, k) in children {
            walk(child, k, out);
        }
    }
    let mut out = Vec::new();
    walk(Vec::new(), Kind::Table, &mut out);
    out
}

fn dotted(path: &[(String, Kind)]) -> String {
    path.iter()
        .map(|(k, _)| k.as_str())
        .collect::<Vec<_>>()
        .join(".")
}

/// A document's level-2 sections: (heading, text up to the next level-2 heading). The text
/// before the first heading has the heading `""`.
fn sections(doc: &str) -> Vec<(String, String)> {
    let mut out = vec![(String::new(), String::new())];
    for line in doc.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            out.push((h.trim().to_string(), String::new()));
        } else if let Some((_, text)) = out.last_mut() {
            text.push_str(line);
            text.push('\n');
        }
    }
    out
}

/// The section documenting the table at `path`: the one headed `[path]` (or `[[path]]`), or
/// else one headed `[parent.NAME]` that names `[path]`.
fn section_of<'a>(
    sections: &'a [(String, String)],
    path: &str,
    kind: Kind,
) -> Option<&'a (String, String)> {
    let written = match kind {
        Kind::Table => format!("`[{path}]`"),
        Kind::Array => format!("`[[{path}]]`"),
    };
    if let Some(s) = sections.iter().find(|(h, _)| h.contains(&written)) {
        return Some(s);
    }
    let (parent, _) = path.rsplit_once('.')?;
    let generic = format!("`[{parent}.NAME]`");
    sections
        .iter()
        .find(|(h, text)| h.contains(&generic) && text.contains(&written))
}

/// The cells of the markdown table rows of `text`, trimmed.
fn table_rows(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .filter(|l| l.trim_start().starts_with('|'))
        .map(|l| {
            l.trim()
                .trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect()
}

/// The keys a section's tables document: in each table whose header has a `key` column, the
/// backticked names in that column.
fn documented_keys(text: &str) -> BTreeSet<String> {
    let mut keys = BTreeSet::new();
    let mut column = None;
    for row in table_rows(text) {
        if row.iter().all(|c| c.chars().all(|ch| "-: ".contains(ch))) {
            continue; // the separator row
        }
        if let Some(k) = row.iter().position(|c| c == "key") {
            column = Some(k);
            continue;
        }
        if let Some(name) = column
            .and_then(|k| row.get(k))
            .and_then(|c| c.strip_prefix('`'))
            .and_then(|c| c.strip_suffix('`'))
        {
            keys.insert(name.to_string());
        }
    }
    keys
}

#[test]
fn the_probe_finds_the_scene_formats_tables() {
    let tables = scene_tables();
    let find = |p: &str| tables.iter().find(|t| t.path == p);
    let top = find("").expect("the top level");
    assert!(top.values.contains(&"format".to_string()), "{top:?}");
    let object = find("object").expect("[[object]]");
    assert_eq!(object.kind, Kind::Array);
    for k in ["shape", "material", "temperature", "radius", "path"] {
        assert!(object.values.iter().any(|v| v == k), "{k}: {object:?}");
    }
    let ice = find("materials.ice").expect("[materials.ice]");
    assert!(ice.values.iter().any(|v| v == "latent_heat"), "{ice:?}");
    for p in [
        "simulation",
        "air",
        "ground",
        "container",
        "fluid",
        "render",
    ] {
        let t = find(p).unwrap_or_else(|| panic!("[{p}] in {tables:?}"));
        assert_eq!(t.kind, Kind::Table);
        assert!(!t.values.is_empty(), "{t:?}");
    }
    // Values are not mistaken for tables.
    let sim = find("simulation").expect("[simulation]");
    assert!(sim.values.iter().any(|v| v == "gravity"), "{sim:?}");
    assert!(sim.tables.is_empty(), "{sim:?}");
}

#[test]
fn the_doc_reader_finds_the_key_rows_of_a_section() {
    let doc = "intro `format = 1`\n\n## `[simulation]`\n\n| key | unit | meaning |\n\
               | --- | --- | --- |\n| `duration` | s | `a |v| b` |\n\n## `[[object]]`\n\n\
               | shape | key | meaning |\n| --- | --- | --- |\n| `box` | `min` | corner |\n\n\
               ## `[materials.NAME]`\n\n`[materials.ice]`, `[materials.snow]`\n\n\
               | | density |\n| --- | --- |\n| ice | 917 |\n";
    let s = sections(doc);
    let (h, text) = section_of(&s, "simulation", Kind::Table).expect("[simulation]");
    assert_eq!(h, "`[simulation]`");
    assert_eq!(
        documented_keys(text),
        BTreeSet::from(["duration".to_string()])
    );
    let (_, text) = section_of(&s, "object", Kind::Array).expect("[[object]]");
    assert_eq!(documented_keys(text), BTreeSet::from(["min".to_string()]));
    assert!(section_of(&s, "object", Kind::Table).is_none());
    let (h, text) = section_of(&s, "materials.ice", Kind::Table).expect("[materials.ice]");
    assert_eq!(h, "`[materials.NAME]`");
    assert!(
        documented_keys(text).is_empty(),
        "a table without a key column"
    );
    assert!(section_of(&s, "materials.water", Kind::Table).is_none());
}

#[test]
fn every_scene_key_is_documented_in_scene_format_md() {
    let doc = read_doc("docs/scene-format.md");
    let sections = sections(&doc);
    let tables = scene_tables();
    let mut problems = Vec::new();
    // The keys each documenting section may list, from every table it documents.
    let mut accepted: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for table in &tables {
        if table.path.is_empty() {
            // Top-level values (`format`) are documented in the text, tables by their
            // sections (below).
            for key in &table.values {
                if !doc.contains(&format!("`{key}`")) && !doc.contains(&format!("`{key} = ")) {
                    problems.push(format!("the top-level key `{key}` is not mentioned"));
                }
            }
            continue;
        }
        if table.values.is_empty() && !table.tables.is_empty() {
            // A table of tables (`[materials]`): its tables have the sections.
            continue;
        }
        let Some((heading, text)) = section_of(&sections, &table.path, table.kind) else {
            problems.push(format!(
                "no section documents the table `[{}]` (a `## ` heading naming it, or one \
                 naming `[PARENT.NAME]` that mentions it)",
                table.path
            ));
            continue;
        };
        let documented = documented_keys(text);
        for key in &table.values {
            if !documented.contains(key) {
                problems.push(format!(
                    "`{}.{key}` is accepted by the parser but has no row in the section \
                     \"## {heading}\"",
                    table.path
                ));
            }
        }
        accepted
            .entry(heading.as_str())
            .or_default()
            .extend(table.values.iter().map(String::as_str));
    }
    for (heading, keys) in &accepted {
        let Some((_, text)) = sections.iter().find(|(h, _)| h == heading) else {
            continue;
        };
        for key in documented_keys(text) {
            if !keys.contains(key.as_str()) {
                problems.push(format!(
                    "the section \"## {heading}\" documents `{key}`, which the parser does \
                     not accept there"
                ));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "docs/scene-format.md and the scene parser disagree:\n  {}",
        problems.join("\n  ")
    );
}

/// The paragraphs of a markdown document (blocks between blank lines).
fn paragraphs(doc: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    for line in doc.lines() {
        if line.trim().is_empty() {
            if out.last().is_some_and(|p| !p.is_empty()) {
                out.push(String::new());
            }
        } else if let Some(p) = out.last_mut() {
            p.push_str(line);
            p.push('\n');
        }
    }
    out
}

#[test]
fn every_built_in_scene_is_listed_in_the_readme_and_scene_format_md() {
    let names: Vec<&str> = BUILTIN_SCENES.iter().map(|(n, _, _)| *n).collect();
    assert!(names.len() >= 7, "{names:?}");
    let mut problems = Vec::new();
    for file in ["README.md", "docs/scene-format.md"] {
        let doc = read_doc(file);
        // The list is the paragraph naming the most built-in scenes; it must name them all.
        let best = paragraphs(&doc)
            .into_iter()
            .map(|p| {
                let missing: Vec<&str> = names
                    .iter()
                    .copied()
                    .filter(|n| !p.contains(&format!("`{n}`")))
                    .collect();
                (missing, p)
            })
            .min_by_key(|(missing, _)| missing.len());
        if let Some((missing, p)) = best
            && !missing.is_empty()
        {
            problems.push(format!(
                "{file}: its list of built-in scenes lacks {}:\n{p}",
                missing
                    .iter()
                    .map(|n| format!("`{n}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_readmes_scenes_parse() {
    let readme = read_doc("README.md");
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in readme.lines() {
        match (&mut current, line.trim()) {
            (None, "```toml") => current = Some(String::new()),
            (Some(_), "```") => blocks.extend(current.take()),
            (Some(b), _) => {
                b.push_str(line);
                b.push('\n');
            }
            (None, _) => {}
        }
    }
    assert!(!blocks.is_empty(), "the README shows a scene");
    for b in &blocks {
        if let Err(e) = parse_scene_str(b, "README.md", Path::new(ROOT)) {
            panic!("the README's scene is rejected: {e}\n{b}");
        }
    }
}
