//! The checks of an output's path before anything is written: not one of the command's inputs
//! nor another output, a regular file or nothing, never a file of a data folder.

use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// Refuses an output that is one of `inputs` or that another of `outputs` names too. Each path
/// comes with the option it was given by (`--csv`, `FILE`), so the message names what the user
/// typed; an option not given (`None`) is passed over.
///
/// # Errors
/// Naming both options and the path.
pub fn check_paths(inputs: &[(&str, Option<&Path>)], outputs: &[(&str, Option<&Path>)]) -> Result<()> {
    let (inputs, outputs) = (given(inputs), given(outputs));
    for (i, (out_name, out)) in outputs.iter().enumerate() {
        if let Some((in_name, _)) = inputs.iter().find(|(_, p)| same_file(p, out)) {
            bail!("{out_name} {} is the input {in_name}: write the output to another file", out.display());
        }
        if let Some((other, _)) = outputs[..i].iter().find(|(_, p)| same_file(p, out)) {
            bail!("{other} and {out_name} name one file, {}: give each output its own", out.display());
        }
    }
    Ok(())
}

/// The options of `list` that were given, with their paths.
fn given<'a>(list: &[(&'a str, Option<&'a Path>)]) -> Vec<(&'a str, &'a Path)> {
    list.iter().filter_map(|&(n, p)| Some((n, p?))).collect()
}

/// Whether two paths name one file: the same file on disk when both exist (links and other
/// spellings included), else the same absolute path once `.` and `..` are resolved.
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(ma), Ok(mb)) => ma.dev() == mb.dev() && ma.ino() == mb.ino(),
        _ => absolute(a) == absolute(b),
    }
}

/// `p` absolute, its folders resolved as the kernel will resolve them once the missing ones
/// are made: component by component, each one that exists through its links, `..` from where
/// that led. So `link/new/../../sessions/S`, `link` a link into a data folder and `new` a
/// folder still to be made, is the data folder's `sessions/S` (looked at lexically, none of
/// its ancestors is the data folder). The last component, the file itself, is not followed.
fn absolute(p: &Path) -> PathBuf {
    use std::path::Component;
    let p = std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
    let Some(name) = p.file_name() else { return p };
    let mut at = PathBuf::new();
    for c in p.parent().map(Path::components).into_iter().flatten() {
        match c {
            Component::ParentDir => {
                at.pop();
            }
            Component::CurDir => {}
            c => {
                at.push(c);
                // Where it exists, the folder as the file system has it (links followed).
                if let Ok(real) = at.canonicalize() {
                    at = real;
                }
            }
        }
    }
    at.join(name)
}

/// Refuses the output `out` given with `option` (`--csv`) unless it can be written as a
/// regular file: a folder, a device, a fifo, a socket or a symbolic link is refused (even with
/// `overwrite`), so is a file of a data folder, and an existing file without `overwrite`.
///
/// # Errors
/// Naming the option, the path and what is wrong.
pub fn check_output(option: &str, out: &Path, overwrite: bool) -> Result<()> {
    not_a_special_file(option, out)?;
    if let Some(folder) = data_folder_of(out) {
        bail!(
            "{option} {} is in the data folder {}: its sessions, patients, plans and index are written by Tonus alone; write the output elsewhere",
            out.display(),
            folder.display()
        );
    }
    // As the path will resolve once its missing folders are made, too.
    if (exists(out) || exists(&absolute(out))) && !overwrite {
        bail!("{} exists; pass --overwrite to replace it", out.display());
    }
    Ok(())
}

/// Refuses `out` when something other than a regular file is at it (a dangling link too).
fn not_a_special_file(option: &str, out: &Path) -> Result<()> {
    not_a_special_file_at(option, out, out)
}

/// [`not_a_special_file`] of what is at `at`, named `out` in the message.
pub(super) fn not_a_special_file_at(option: &str, at: &Path, out: &Path) -> Result<()> {
    let Ok(m) = std::fs::symlink_metadata(at) else { return Ok(()) };
    let kind = special_kind(m.file_type());
    match kind {
        None => Ok(()),
        Some("a folder") => bail!("{option} {} is a folder; give a file name", out.display()),
        Some(kind) => bail!(
            "{option} {} is {kind}: Tonus writes an output only to a regular file, never over anything else (not even with --overwrite)",
            out.display()
        ),
    }
}

/// What a file type is when it is not a regular file (`None` for a regular file).
pub(super) fn special_kind(t: std::fs::FileType) -> Option<&'static str> {
    use std::os::unix::fs::FileTypeExt;
    if t.is_file() {
        None
    } else if t.is_symlink() {
        Some("a symbolic link")
    } else if t.is_dir() {
        Some("a folder")
    } else if t.is_block_device() || t.is_char_device() {
        Some("a device")
    } else if t.is_fifo() {
        Some("a fifo")
    } else if t.is_socket() {
        Some("a socket")
    } else {
        Some("not a regular file")
    }
}

/// The data folder `path` lies in, if any: an enclosing folder with the index
/// (`registry.sqlite`) or with both `patients/` and `sessions/` (a data folder whose index was
/// lost is one still). The path is resolved through its folder, so `..` and links to the
/// folder do not hide it.
#[must_use]
pub fn data_folder_of(path: &Path) -> Option<PathBuf> {
    let abs = absolute(path);
    abs.parent()?.ancestors().find(|d| is_data_folder(d)).map(Path::to_owned)
}

/// Whether `dir` is a data folder (see [`data_folder_of`]).
#[must_use]
pub fn is_data_folder(dir: &Path) -> bool {
    let is = |name: &str, kind: Entry| {
        std::fs::symlink_metadata(dir.join(name)).is_ok_and(|m| match kind {
            Entry::Folder => m.is_dir(),
            Entry::File => m.is_file(),
        })
    };
    is(crate::disk::registry::INDEX_FILE, Entry::File)
        || (is("patients", Entry::Folder) && is("sessions", Entry::Folder))
}

/// What an entry of a data folder is (never a link to one).
#[derive(Clone, Copy)]
enum Entry {
    /// A regular file (the index).
    File,
    /// A folder (`patients/`, `sessions/`).
    Folder,
}

/// Whether something is at `path`: a file, a folder, or a symbolic link, dangling or not (a
/// dangling link is replaced only with `--overwrite` too).
#[must_use]
pub fn exists(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    use super::super::tests::dir;

    #[test]
    fn an_output_on_an_input_or_on_another_output_is_refused() {
        let d = dir("paths");
        let s = d.join("s.session");
        std::fs::write(&s, b"x").expect("write");
        let again = d.join(".").join("s.session");
        let e = check_paths(&[("FILE", Some(&s))], &[("--csv", Some(&again))]).expect_err("onto the input");
        assert!(e.to_string().starts_with("--csv ") && e.to_string().contains("is the input FILE"), "{e}");
        // A hard link is the same file under another name.
        let link = d.join("link.session");
        std::fs::hard_link(&s, &link).expect("link");
        assert!(check_paths(&[("FILE", Some(&s))], &[("--c3d", Some(&link))]).is_err());
        // Two outputs on one new path, spelled two ways.
        let x = d.join("x.out");
        let x2 = d.join("sub").join("..").join("x.out");
        std::fs::create_dir_all(d.join("sub")).expect("sub");
        let e = check_paths(&[("FILE", Some(&s))], &[("--csv", Some(&x)), ("--c3d", Some(&x2))]).expect_err("one file");
        assert!(e.to_string().starts_with("--csv and --c3d name one file"), "{e}");
        check_paths(
            &[("FILE", Some(&s))],
            &[("--csv", Some(&d.join("a.csv"))), ("--c3d", Some(&d.join("a.c3d"))), ("--json", None)],
        )
        .expect("distinct");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_file_of_a_data_folder_is_no_output() {
        let d = dir("datafolder");
        let data = d.join("data");
        for sub in ["patients", "sessions"] {
            std::fs::create_dir_all(data.join(sub)).expect("folder");
        }
        let inside = data.join("sessions").join("x.session");
        assert_eq!(data_folder_of(&inside).as_deref(), Some(data.as_path()));
        // However it is spelled.
        let spelled = d.join("data").join("patients").join("..").join("sessions").join("x.session");
        assert_eq!(data_folder_of(&spelled).as_deref(), Some(data.as_path()));
        let e = check_output("--out", &inside, true).expect_err("in the data folder");
        assert!(e.to_string().contains("is in the data folder"), "{e}");
        // The index alone marks one too (its folders may be missing).
        let other = d.join("other");
        std::fs::create_dir_all(&other).expect("other");
        assert_eq!(data_folder_of(&other.join("registry.sqlite")), None);
        std::fs::write(other.join("registry.sqlite"), b"").expect("index");
        assert_eq!(data_folder_of(&other.join("registry.sqlite")).as_deref(), Some(other.as_path()));
        assert_eq!(data_folder_of(&d.join("free.csv")), None);
        let _ = std::fs::remove_dir_all(&d);
    }
}
