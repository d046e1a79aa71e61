//! The panel's "Labels" section for a label map: each label's visibility, colour and opacity,
//! applied by rebuilding the categorical transfer function from the edited [`LabelTable`].

use crate::error::Result;
use crate::scene::labels::{label_counts, LabelTable, MAX_LABEL_SPAN};
use crate::scene::volume::Volume;
use crate::scene::Scene;

/// The label table the viewer edits, with each label's voxel count in the whole volume.
///
/// Colours are linear RGB, as the table holds them; egui's picker
/// ([`egui::color_picker::color_edit_button_rgb`]) edits linear RGB and shows it sRGB-encoded,
/// so the swatch is the colour a fully opaque label is drawn in.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelEditor {
    table: LabelTable,
    /// `(value, voxels)` ascending; empty where the volume's values could not be counted.
    counts: Vec<(i64, u64)>,
}

impl LabelEditor {
    /// An editor starting from `table`, counting the labels of `volume` (the whole volume).
    pub fn new(table: LabelTable, volume: &Volume) -> LabelEditor {
        let counts = label_counts(volume, MAX_LABEL_SPAN as usize + 1).unwrap_or_default();
        LabelEditor { table, counts }
    }

    /// The table as edited.
    pub fn table(&self) -> &LabelTable {
        &self.table
    }

    /// Voxels of label `value` in the volume (`None` where not counted).
    pub fn voxels(&self, value: i64) -> Option<u64> {
        self.counts
            .binary_search_by_key(&value, |c| c.0)
            .ok()
            .map(|i| self.counts[i].1)
    }

    /// Shows or hides label `value`. Refused: a value the table does not list.
    pub fn set_visible(&mut self, value: i64, visible: bool) -> Result<()> {
        self.table = self.table.edited(value, |e| e.visible = visible)?;
        Ok(())
    }

    /// Sets label `value`'s colour (linear RGB). Refused: a value the table does not list, a
    /// component outside `[0, 1]`.
    pub fn set_color(&mut self, value: i64, color: [f64; 3]) -> Result<()> {
        self.table = self.table.edited(value, |e| e.color = color)?;
        Ok(())
    }

    /// Sets label `value`'s opacity (per opacity unit distance). Refused: a value the table
    /// does not list, an opacity outside `[0, 1]`.
    pub fn set_opacity(&mut self, value: i64, opacity: f64) -> Result<()> {
        self.table = self.table.edited(value, |e| e.opacity = opacity)?;
        Ok(())
    }

    /// Gives `scene` the table's categorical transfer function.
    pub fn apply(&self, scene: &mut Scene) -> Result<()> {
        scene.set_transfer_function(self.table.transfer_function()?);
        Ok(())
    }

    /// Shows the section: per label a visibility checkbox with its value and name (its voxel
    /// count on hover), a colour button and an opacity; "show all" and "hide all" buttons.
    /// Returns whether the table changed (apply it with [`LabelEditor::apply`]); an edit the
    /// table refuses is the error, the table as it was.
    pub fn ui(&mut self, ui: &mut egui::Ui) -> Result<bool> {
        let mut edits: Vec<Edit> = Vec::new();
        ui.horizontal(|ui| {
            for (label, visible) in [("show all", true), ("hide all", false)] {
                if ui.button(label).clicked() {
                    edits.extend(
                        self.table
                            .entries()
                            .iter()
                            .filter(|e| e.visible != visible)
                            .map(|e| Edit::Visible(e.value, visible)),
                    );
                }
            }
        });
        let rows = self.table.entries().len();
        let row_height = ui.spacing().interact_size.y + ui.spacing().item_spacing.y;
        egui::ScrollArea::vertical()
            .id_salt("volslice labels")
            .max_height(240.0)
            .show_rows(ui, row_height, rows, |ui, range| {
                for e in &self.table.entries()[range] {
                    ui.horizontal(|ui| {
                        let mut visible = e.visible;
                        let text = match &e.name {
                            Some(name) => format!("{} {name}", e.value),
                            None => e.value.to_string(),
                        };
                        let count = self
                            .voxels(e.value)
                            .map_or("not counted".to_string(), |n| format!("{n} voxels"));
                        if ui
                            .checkbox(&mut visible, text)
                            .on_hover_text(count)
                            .changed()
                        {
                            edits.push(Edit::Visible(e.value, visible));
                        }
                        let mut rgb = e.color.map(|c| c as f32);
                        if egui::color_picker::color_edit_button_rgb(ui, &mut rgb).changed() {
                            edits.push(Edit::Color(
                                e.value,
                                rgb.map(|c| f64::from(c.clamp(0.0, 1.0))),
                            ));
                        }
                        let mut opacity = e.opacity;
                        if ui
                            .add(
                                egui::DragValue::new(&mut opacity)
                                    .range(0.0..=1.0)
                                    .speed(0.005)
                                    .max_decimals(3),
                            )
                            .on_hover_text("opacity per opacity unit distance")
                            .changed()
                        {
                            edits.push(Edit::Opacity(e.value, opacity));
                        }
                    });
                }
            });
        if edits.is_empty() {
            return Ok(false);
        }
        let mut next = self.clone();
        for edit in edits {
            match edit {
                Edit::Visible(v, on) => next.set_visible(v, on)?,
                Edit::Color(v, c) => next.set_color(v, c)?,
                Edit::Opacity(v, a) => next.set_opacity(v, a)?,
            }
        }
        *self = next;
        Ok(true)
    }
}

/// One change the section's widgets asked for.
enum Edit {
    Visible(i64, bool),
    Color(i64, [f64; 3]),
    Opacity(i64, f64),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::volume::ScalarData;

    #[test]
    fn edits_reach_the_table_and_bad_ones_leave_it() {
        let data: Vec<u8> = (0..64).map(|i| [0, 4, 7, 4][i % 4]).collect();
        let v = Volume::new([4, 4, 4], [1.0; 3], ScalarData::U8(data)).unwrap();
        let mut ed = LabelEditor::new(LabelTable::default_for(&v).unwrap(), &v);
        assert_eq!(
            (ed.voxels(4), ed.voxels(7), ed.voxels(5)),
            (Some(32), Some(16), None)
        );
        ed.set_visible(4, false).unwrap();
        ed.set_color(7, [0.0, 1.0, 0.0]).unwrap();
        ed.set_opacity(7, 0.25).unwrap();
        let tf = ed.table().transfer_function().unwrap();
        assert_eq!(tf.eval(4.0).1, 0.0);
        assert_eq!(tf.eval(7.0), ([0.0, 1.0, 0.0], 0.25));
        let before = ed.clone();
        assert!(ed
            .set_visible(5, true)
            .unwrap_err()
            .to_string()
            .contains("label"));
        assert!(ed.set_color(7, [2.0, 0.0, 0.0]).is_err());
        assert!(ed.set_opacity(7, -1.0).is_err());
        assert_eq!(ed, before);
    }
}
