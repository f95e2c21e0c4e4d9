"""dvao.render"""
